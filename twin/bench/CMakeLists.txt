# orocos-kdl, the IK benchmark's peer, is found at the top (no benchmarks without it).

add_executable(braccio-kinematics-bench kinematics_bench.cpp)
target_link_libraries(braccio-kinematics-bench PRIVATE braccio::model braccio::build_paths ${orocos_kdl_LIBRARIES})
braccio_warnings(braccio-kinematics-bench)
