physics:
  step_s: 0.003
  servo_frame_s: 0.02
objects:
  - {name: ball, shape: cylinder}
