log: {level: "in\0fo"}
