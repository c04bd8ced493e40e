physics: {step_s: 0.001, solver_iterations: 15, servo_frame_s: 0.02, servo_time_constant_s: 0.003, gravity_m_s2: [0, 0, -9.81]}
table: {size_m: [0.8, 0.8, 0.04], friction: 0.8}
arm: {finger_friction: 1.0, link_friction: 0.5}
objects: [ball]
