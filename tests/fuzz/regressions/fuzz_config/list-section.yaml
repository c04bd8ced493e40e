limits: [1, 2]
physics: [1, 2]
