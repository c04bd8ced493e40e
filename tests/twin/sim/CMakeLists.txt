# The twin's tests: a real Bullet world, no mocks. Added from tests/CMakeLists.txt.

# Scene parsing and the grasp state machine: no physics.
braccio_add_test(braccio_sim_unit_tests
  SOURCES scene_test.cpp grasp_monitor_test.cpp
  LIBS braccio::sim)

# The world: servos, refusals, faults, determinism (a few seconds of sim each).
braccio_add_test(braccio_sim_world_tests
  SOURCES twin_world_test.cpp
  LIBS braccio::sim
  LABELS slow)

# Grasping by contact: the full pick and place of the ball and the box, objects at rest.
braccio_add_test(braccio_sim_grasp_tests
  SOURCES pick_place_test.cpp
  LIBS braccio::sim
  LABELS slow)

# A dropped object, made honestly: a scene whose ball the gripper cannot hold.
braccio_add_test(braccio_sim_drop_tests
  SOURCES drop_test.cpp
  LIBS braccio::sim
  LABELS slow)

# Faults on demand: a stalled servo, an object whose friction is lowered until it slips.
braccio_add_test(braccio_sim_fault_tests
  SOURCES fault_test.cpp
  LIBS braccio::sim
  LABELS slow)
