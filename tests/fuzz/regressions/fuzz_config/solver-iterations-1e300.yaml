physics: {step_s: 0.001, solver_iterations: 1e300, servo_frame_s: 0.02, servo_time_constant_s: 0.01, gravity_m_s2: [0, 0, -9.81]}
