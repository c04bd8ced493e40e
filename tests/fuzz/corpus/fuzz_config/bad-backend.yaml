backend:
  kind: twin
  twin: {pacing: 1e-300, scene: [1, 2]}
log: {level: verbose}
