# planning: motion requests turned into timed joint setpoints (SI units, no protobuf).
add_library(braccio_planning
  src/planner.cpp
  src/motion_timing.cpp
  src/pick_place.cpp
  src/trajectory.cpp
  src/spline.cpp)
add_library(braccio::planning ALIAS braccio_planning)
target_include_directories(braccio_planning PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(braccio_planning PUBLIC braccio::model)
braccio_warnings(braccio_planning)
