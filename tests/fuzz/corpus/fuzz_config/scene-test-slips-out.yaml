# A test scene (tests/twin/sim/drop_test.cpp): default.yaml with a ball the gripper holds only
# for a moment. The ball is slippery (friction 0.2 against the default's 0.8; the pads' contact
# gets 0.2 x 1.0) and heavy (100 g against 30 g): the twin's scripted pick (the 50 mm/s lift of
# sim/scripted_pick_place.hpp) lifts it off the table slipping, and it falls out of the pads
# some 10 mm up, during the lift (grasp state slipping, then dropped). Friction 0.18..0.22 at
# 100 g all drop it during that lift; below, it slides back onto the table; above, it is carried.
#
# The default scene: the lab report's worked example on a table. The ball sits under the lab report's
# first pick point (-130, -130) mm and the box under its second (160, -200) mm.
#
# Units are SI and named in the keys (m, kg, s, deg). World frame as in braccio.urdf: z up,
# the table top at z = 0, the arm's base axis is the world z axis. Friction coefficients are
# Bullet's per-body values; a contact uses the product of its two bodies' values.

physics:
  step_s: 0.001               # 1 kHz: what held the grasps (shared/reference/braccio-facts.md)
  solver_iterations: 15       # holds both grasps (slip ~0.01-0.03 mm); 50 costs 3x for nothing
  servo_frame_s: 0.020        # commands are taken at the servo frame rate (50 Hz)
  servo_time_constant_s: 0.003  # position loop: full speed until ~1 deg from target; holds the
                                # stretched arm within 0.025 deg at 15 iterations (0.04 at 5 ms)
  gravity_m_s2: [0.0, 0.0, -9.81]

table:
  size_m: [0.80, 0.80, 0.04]  # top face at z = 0, centred under the base
  height_m: 0.75              # the floor under the table
  friction: 0.8

arm:
  finger_friction: 1.0
  link_friction: 0.5

objects:
  - name: ball
    shape: sphere
    diameter_m: 0.040
    mass_kg: 0.100    # heavy: 100 g against the default 30 g
    position_m: [-0.130, -0.130, 0.020]
    yaw_deg: 0.0
    friction: 0.2     # slippery: 0.2 against the default 0.8
    rolling_friction: 0.0005  # a ball pinched at two points needs a little, or it spins out
    spinning_friction: 0.002
    # Anchors here, unlike the spike in braccio-facts.md: without them the ball creeps outwards
    # under the pads during the base turn (velocity-level friction cannot correct the step's
    # integration drift, w^2 r dt^2 / 2 per step): 0.76 mm over a 90-degree turn. With them it
    # holds to 0.013 mm, once TwinWorld turns the anchored contacts' normals with the hand
    # (Bullet keeps an anchored point's normal where it was at the grasp).
    friction_anchor: true
  - name: box
    shape: box
    size_m: [0.030, 0.030, 0.030]
    mass_kg: 0.030
    position_m: [0.160, -0.200, 0.015]
    # Square to the arm: at 256 mm reach the hand tilts 14.5 deg off vertical (wrist pitch at
    # its limit), and only with the fingers closing along the arm plane's normal do the pads
    # stay vertical and meet the box's faces flat.
    yaw_deg: -51.34
    friction: 0.8
    friction_anchor: true
