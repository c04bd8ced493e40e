# planning: motion requests turned into timed joint setpoints (SI units, no protobuf).
braccio_room(planning
  SOURCES
    src/planner.cpp
    src/motion_timing.cpp
    src/pick_place.cpp
    src/trajectory.cpp
    src/spline.cpp
    src/plan_interrupt.cpp
  PUBLIC braccio::model)
