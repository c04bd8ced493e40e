physics: 3
