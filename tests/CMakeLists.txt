# braccio_add_test(<name> SOURCES ... LIBS ... [LABELS ...]): one GoogleTest executable,
# its tests discovered into CTest. Label slow suites "slow" so `ctest -LE slow` skips them.
set(BRACCIO_TESTS_DIR ${CMAKE_CURRENT_SOURCE_DIR})
function(braccio_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} braccio::build_paths GTest::gtest GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${BRACCIO_TESTS_DIR})  # time_scale.hpp
  braccio_warnings(${name})
  set(labels ${ARG_LABELS})
  if(NOT labels)
    set(labels fast)
  endif()
  gtest_discover_tests(${name} PROPERTIES LABELS "${labels}" DISCOVERY_TIMEOUT 60)
endfunction()

braccio_add_test(model_test
  SOURCES
    twin/model/law_of_cosines_test.cpp
    twin/model/arm_model_test.cpp
    twin/model/urdf_consistency_test.cpp
    twin/model/servo_calibration_test.cpp
    twin/model/forward_kinematics_test.cpp
    twin/model/workspace_test.cpp
    twin/model/floor_guard_test.cpp
    twin/model/inverse_kinematics_test.cpp
    twin/model/ik_no_solution_oracle_test.cpp
  LIBS braccio::model)

add_subdirectory(twin/sim)

braccio_add_test(model_sweep_test
  SOURCES twin/model/ik_workspace_sweep_test.cpp twin/model/ik_no_solution_oracle_sweep_test.cpp
  LIBS braccio::model
  LABELS slow)

add_subdirectory(support)
add_subdirectory(gateway)
add_subdirectory(integration)
add_subdirectory(firmware)
add_subdirectory(fuzz)
add_subdirectory(web)

# The fidelity bench (issue 10): the lab report's task on the twin and with the firmware in the
# loop; its figures are deterministic, so CTest holds it to its goals (1 deg, 2 mm).
if(TARGET braccio-fidelity-bench)
  add_test(NAME fidelity_bench COMMAND braccio-fidelity-bench --check)
  set_tests_properties(fidelity_bench PROPERTIES LABELS "bench;firmware" TIMEOUT 120)
endif()
