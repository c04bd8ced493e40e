limits: [1, 2
