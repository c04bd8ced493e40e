find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(urdfdom REQUIRED)

# braccio_cell_types: the words more than one room speaks (include/braccio/common/
# cell_types.hpp: the grasp state, the fault kinds, the slip friction's range). Header-only and
# dependency-free, so that the twin, the emulator's host (firmware/sim), the harness records and
# the gateway can all stand on it.
add_library(braccio_cell_types INTERFACE)
add_library(braccio::cell_types ALIAS braccio_cell_types)
target_include_directories(braccio_cell_types INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)

# braccio_model: the arm from the URDF, kinematics, workspace and floor guard.
add_library(braccio_model
  src/model/arm_model.cpp
  src/model/servo_calibration.cpp
  src/model/forward_kinematics.cpp
  src/model/law_of_cosines.cpp
  src/model/inverse_kinematics.cpp
  src/model/workspace.cpp
  src/model/floor_guard.cpp
  src/model/lab_report_convention.cpp
  src/model/grasp_alignment.cpp)
add_library(braccio::model ALIAS braccio_model)
target_include_directories(braccio_model PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(braccio_model SYSTEM PRIVATE ${urdfdom_INCLUDE_DIRS})
target_link_libraries(braccio_model PUBLIC Eigen3::Eigen PRIVATE ${urdfdom_LIBRARIES} tinyxml)
braccio_warnings(braccio_model)

# braccio_yaml: YamlReader (include/braccio/common/yaml_reader.hpp), for every YAML file read.
find_package(yaml-cpp REQUIRED)
add_library(braccio_yaml INTERFACE)
add_library(braccio::yaml ALIAS braccio_yaml)
target_include_directories(braccio_yaml INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(braccio_yaml INTERFACE yaml-cpp Eigen3::Eigen)

add_executable(braccio-kinematics-demo apps/kinematics_demo.cpp)
target_link_libraries(braccio-kinematics-demo PRIVATE braccio::model braccio::build_paths)
braccio_warnings(braccio-kinematics-demo)

if(BRACCIO_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
include(sim.cmake)
