find_package(orocos_kdl REQUIRED)  # the IK benchmark's peer

add_executable(braccio-kinematics-bench kinematics_bench.cpp)
target_link_libraries(braccio-kinematics-bench PRIVATE braccio::model ${orocos_kdl_LIBRARIES})
braccio_warnings(braccio-kinematics-bench)
