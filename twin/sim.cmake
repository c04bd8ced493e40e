# braccio_sim: the twin, the Braccio in Bullet (double precision) with servo actuators and
# grasping by contact. Included from twin/CMakeLists.txt.

# Debian ships Bullet in both precisions; the -float64 build with BT_USE_DOUBLE_PRECISION keeps
# GJK from sinking spheres into boxes. Its pkg-config file gives the define and absolute paths
# (BulletConfig.cmake gives include paths relative to BULLET_ROOT_DIR).
find_package(PkgConfig REQUIRED)
pkg_check_modules(BULLET REQUIRED IMPORTED_TARGET bullet-float64)

add_library(braccio_sim
  src/sim/scene.cpp
  src/sim/arm_multibody.cpp
  src/sim/servo_actuator.cpp
  src/sim/grasp_monitor.cpp
  src/sim/twin_world.cpp
  src/sim/scripted_pick_place.cpp)
add_library(braccio::sim ALIAS braccio_sim)
target_include_directories(braccio_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# Bullet stays private: no public header includes it.
target_link_libraries(braccio_sim PUBLIC braccio::model braccio::cell_types PRIVATE PkgConfig::BULLET braccio::yaml)
braccio_warnings(braccio_sim)

add_executable(braccio-twin-demo apps/twin_demo.cpp)
target_link_libraries(braccio-twin-demo PRIVATE braccio::sim braccio::build_paths)
braccio_warnings(braccio-twin-demo)

if(BRACCIO_BUILD_BENCHMARKS)
  add_executable(braccio-twin-bench bench/twin_bench.cpp)
  target_link_libraries(braccio-twin-bench PRIVATE braccio::sim braccio::build_paths)
  braccio_warnings(braccio-twin-bench)
endif()
