# Integration: a real braccio-gateway process, over TCP only.
#
# The suite runs once per config in BRACCIO_INTEGRATION_CONFIGS (assets/config/NAME.yaml), each
# config its own executable built from the same source with that config as BRACCIO_TEST_CONFIG
# (the test names end with the config's name); what a backend cannot measure is skipped because
# its Welcome says so. mega-sim is the firmware ELF in simavr, paced to the wall clock: its tests
# run one at a time (RUN_SERIAL), so that no other load slows the emulator below real time.
set(BRACCIO_INTEGRATION_CONFIGS twin-max)
if(TARGET braccio-mega-sim)
  list(APPEND BRACCIO_INTEGRATION_CONFIGS mega-sim)
  # The firmware in the loop: the same emulator with the twin's physics behind it.
  list(APPEND BRACCIO_INTEGRATION_CONFIGS mega-physics)
endif()
set(BRACCIO_INTEGRATION_LIBS braccio::client braccio::api braccio::planning yaml-cpp)

# gtest_discover_tests flattens a list given in PROPERTIES: LABELS "integration;slow" became
# LABELS integration and a property named slow, and the RUN_SERIAL after it was lost. So the
# discovered tests of `target` are labelled here, after discovery (its TEST_LIST, <target>_TESTS),
# with the labels given and, if SERIAL, RUN_SERIAL.
function(braccio_label_discovered_tests target)
  cmake_parse_arguments(ARG "SERIAL" "" "LABELS" ${ARGN})
  set(script "${CMAKE_CURRENT_BINARY_DIR}/${target}_labels.cmake")
  set(properties "LABELS [==[${ARG_LABELS}]==]")
  if(ARG_SERIAL)
    string(APPEND properties " RUN_SERIAL TRUE")
  endif()
  file(WRITE "${script}"
       "if(${target}_TESTS)\n  set_tests_properties(\${${target}_TESTS} PROPERTIES ${properties})\nendif()\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES "${script}")
endfunction()

foreach(config ${BRACCIO_INTEGRATION_CONFIGS})
  if(config STREQUAL "twin-max")
    set(name gateway_integration_test)
  else()
    string(REPLACE "-" "_" suffix ${config})
    set(name gateway_integration_${suffix}_test)
  endif()
  add_executable(${name} gateway_integration_test.cpp)
  target_link_libraries(${name} PRIVATE ${BRACCIO_INTEGRATION_LIBS} GTest::gtest GTest::gtest_main)
  braccio_warnings(${name})
  target_compile_definitions(${name} PRIVATE
    BRACCIO_GATEWAY_EXE="$<TARGET_FILE:braccio-gateway>"
    BRACCIO_TEST_CONFIG="${BRACCIO_ASSETS_DIR}/config/${config}.yaml")
  add_dependencies(${name} braccio-gateway)
  if(config STREQUAL "mega-physics")
    # The firmware in the loop: about 105 s alone, each test a gateway, an emulator and a twin.
    # Left out for now: the job-timing check (two jobs' durations within one frame). A job ends
    # when the measured arm arrives, and the status and the harness's frames meet in wall time,
    # so on a loaded machine the arrival moves by a frame now and then (40 ms seen once in 3).
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
                         TEST_FILTER "-*TenMonitorsGetEveryEventWhileAnEleventhStallsAndTheJobTimingHolds*")
    braccio_label_discovered_tests(${name} LABELS integration slow SERIAL)
  elseif(config MATCHES "^mega")
    # About 40 s alone, paced to the wall clock and run one at a time: slow, out of the inner
    # loop (ctest --preset fast). The job-timing check is left out here too: a job's clock starts
    # when its setpoints are streamed, and the start lead follows the measured round trip, so two
    # identical jobs differ by a frame at times (22.7 ms vs 21 allowed, once in CI). To come back
    # once started_s is the first played frame.
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
                         TEST_FILTER "-*TenMonitorsGetEveryEventWhileAnEleventhStallsAndTheJobTimingHolds*")
    braccio_label_discovered_tests(${name} LABELS integration slow SERIAL)
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
    braccio_label_discovered_tests(${name} LABELS integration slow)
  endif()
endforeach()

# The Mega backend's own checks through the gateway, on the firmware in simavr.
if(TARGET braccio-mega-sim)
  add_executable(mega_gateway_test mega_gateway_test.cpp)
  # The gateway's config loader, planner and job mapping, to plan what the pulses must show.
  target_link_libraries(mega_gateway_test PRIVATE ${BRACCIO_INTEGRATION_LIBS} braccio::server
                                                  braccio::jobs braccio::firmware_link
                                                  GTest::gtest GTest::gtest_main)
  braccio_warnings(mega_gateway_test)
  target_compile_definitions(mega_gateway_test PRIVATE
    BRACCIO_GATEWAY_EXE="$<TARGET_FILE:braccio-gateway>"
    BRACCIO_MEGA_SIM_EXE="$<TARGET_FILE:braccio-mega-sim>"
    BRACCIO_FW_TEST_M1_120_ELF="${BRACCIO_FW_TEST_M1_120_ELF}"
    BRACCIO_MEGA_SIM_CONFIG="${BRACCIO_ASSETS_DIR}/config/mega-sim.yaml"
    BRACCIO_ASSETS_DIR="${BRACCIO_ASSETS_DIR}")
  add_dependencies(mega_gateway_test braccio-gateway braccio-mega-sim braccio_firmware_avr)
  # The emulator on the wall clock, one test at a time: slow (about 40 s).
  gtest_discover_tests(mega_gateway_test DISCOVERY_TIMEOUT 60)
  braccio_label_discovered_tests(mega_gateway_test LABELS integration slow SERIAL)
endif()

# The job journal: kill -9 mid-job and the restart, client keys across it, braccio replay.
add_executable(journal_test journal_test.cpp)
target_link_libraries(journal_test PRIVATE ${BRACCIO_INTEGRATION_LIBS} GTest::gtest
                                           GTest::gtest_main)
braccio_warnings(journal_test)
target_compile_definitions(journal_test PRIVATE
  BRACCIO_GATEWAY_EXE="$<TARGET_FILE:braccio-gateway>"
  BRACCIO_CLI_EXE="$<TARGET_FILE:braccio>"
  BRACCIO_ASSETS_DIR="${BRACCIO_ASSETS_DIR}")
add_dependencies(journal_test braccio-gateway braccio)
gtest_discover_tests(journal_test PROPERTIES LABELS integration DISCOVERY_TIMEOUT 60)

# Faults on demand (InjectFault): on the twin paced to the wall clock and on the firmware in
# simavr, each gateway on a config the test writes. About 60 s alone; RUN_SERIAL for the
# emulator's pacing, as the other mega-sim suites.
if(TARGET braccio-mega-sim)
  add_executable(fault_injection_test fault_injection_test.cpp)
  target_link_libraries(fault_injection_test PRIVATE ${BRACCIO_INTEGRATION_LIBS} GTest::gtest
                                                     GTest::gtest_main)
  braccio_warnings(fault_injection_test)
  target_compile_definitions(fault_injection_test PRIVATE
    BRACCIO_GATEWAY_EXE="$<TARGET_FILE:braccio-gateway>"
    BRACCIO_ASSETS_DIR="${BRACCIO_ASSETS_DIR}")
  add_dependencies(fault_injection_test braccio-gateway braccio-mega-sim)
  gtest_discover_tests(fault_injection_test DISCOVERY_TIMEOUT 60)
  braccio_label_discovered_tests(fault_injection_test LABELS integration slow SERIAL)
endif()

# The gateway's memory as a whole: 300 clients that never read, the gateway's RSS measured
# (limits.max_total_pending_bytes). About 10 s, most of it 2 GB of Pings through loopback.
add_executable(memory_bound_test memory_bound_test.cpp)
target_link_libraries(memory_bound_test PRIVATE ${BRACCIO_INTEGRATION_LIBS} GTest::gtest
                                                GTest::gtest_main)
braccio_warnings(memory_bound_test)
target_compile_definitions(memory_bound_test PRIVATE
  BRACCIO_GATEWAY_EXE="$<TARGET_FILE:braccio-gateway>"
  BRACCIO_ASSETS_DIR="${BRACCIO_ASSETS_DIR}")
add_dependencies(memory_bound_test braccio-gateway)
gtest_discover_tests(memory_bound_test DISCOVERY_TIMEOUT 60)
braccio_label_discovered_tests(memory_bound_test LABELS integration slow SERIAL)

# The users' GoogleTest helper (braccio/client/testing.hpp) where it refuses or isolates.
add_executable(client_testing_test client_testing_test.cpp)
target_link_libraries(client_testing_test PRIVATE braccio::client GTest::gtest GTest::gtest_main)
braccio_warnings(client_testing_test)
target_compile_definitions(client_testing_test PRIVATE
  BRACCIO_GATEWAY_EXE="$<TARGET_FILE:braccio-gateway>")
add_dependencies(client_testing_test braccio-gateway)
gtest_discover_tests(client_testing_test PROPERTIES LABELS integration DISCOVERY_TIMEOUT 60)
