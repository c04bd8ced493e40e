# Integration: a real braccio-gateway process, over TCP only.
#
# The suite runs once per config in BRACCIO_INTEGRATION_CONFIGS (assets/config/NAME.yaml), each
# config its own executable built from the same source with that config as BRACCIO_TEST_CONFIG
# (the test names end with the config's name); what a backend cannot measure is skipped because
# its Welcome says so. mega-sim is the firmware ELF in simavr, paced to the wall clock. The
# emulator's suites wait on the wall clock more than they compute (measured alone: mega-sim 10 s
# of CPU in 39 s, mega-physics 18 s in 54 s, MegaGateway and FaultGateway 8 s in 48 s), so they
# run beside other tests, each gateway on its own port and pty.
set(BRACCIO_INTEGRATION_CONFIGS twin-max)
if(TARGET braccio-mega-sim)
  list(APPEND BRACCIO_INTEGRATION_CONFIGS mega-sim)
  # The firmware in the loop: the same emulator with the twin's physics behind it.
  list(APPEND BRACCIO_INTEGRATION_CONFIGS mega-physics)
endif()
set(BRACCIO_INTEGRATION_LIBS
    braccio::client braccio::api braccio::planning yaml-cpp braccio::test_support)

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

# One executable for every config: its suite is instantiated once per config (test names end
# with the config's name), the list passed by name, not path, so no compile flag holds a path.
add_executable(gateway_integration_test gateway_integration_test.cpp)
target_link_libraries(gateway_integration_test PRIVATE ${BRACCIO_INTEGRATION_LIBS}
                                                       braccio::build_paths GTest::gtest GTest::gtest_main)
target_include_directories(gateway_integration_test PRIVATE ${BRACCIO_TESTS_DIR})
braccio_warnings(gateway_integration_test)
list(JOIN BRACCIO_INTEGRATION_CONFIGS ":" _configs)
target_compile_definitions(gateway_integration_test PRIVATE BRACCIO_TEST_CONFIGS="${_configs}")
add_dependencies(gateway_integration_test braccio-gateway)
# Each test is slow: a gateway, on mega-sim paced to the wall clock (about 40 s in all alone),
# on mega-physics an emulator and a twin besides (about 55 s alone). Left out on mega-physics:
# the job-timing check (two jobs' durations within one frame). A job's clock starts at its first
# played frame, but it ends when the measured arm arrives, and the status and the harness's
# frames meet in wall time, so on a loaded machine the arrival moves by frames (63 ms seen under
# ASan; on mega-sim, where the arrival is the firmware's own, it holds).
gtest_discover_tests(gateway_integration_test DISCOVERY_TIMEOUT 60
  TEST_FILTER "-*TenMonitorsGetEveryEventWhileAnEleventhStallsAndTheJobTimingHolds/mega_physics*")
braccio_label_discovered_tests(gateway_integration_test LABELS integration slow)

# A suite of its own against real gateway processes: `name`.cpp linked with LIBS (default the
# integration libraries) and braccio::build_paths (where braccio-gateway is),
# built after it and DEPENDS; labelled integration, with SLOW or PACED slow too, and with SLOW run
# one at a time (a suite that loads the machine); PACED waits on the wall clock beside others.
function(braccio_gateway_process_test name)
  cmake_parse_arguments(ARG "SLOW;PACED" "" "LIBS;DEPENDS" ${ARGN})
  if(NOT ARG_LIBS)
    set(ARG_LIBS ${BRACCIO_INTEGRATION_LIBS})
  endif()
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} braccio::build_paths GTest::gtest
                                        GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${BRACCIO_TESTS_DIR})
  braccio_warnings(${name})
  add_dependencies(${name} braccio-gateway ${ARG_DEPENDS})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
  if(ARG_SLOW)
    braccio_label_discovered_tests(${name} LABELS integration slow SERIAL)
  elseif(ARG_PACED)
    braccio_label_discovered_tests(${name} LABELS integration slow)
  else()
    braccio_label_discovered_tests(${name} LABELS integration)
  endif()
endfunction()

# The Mega backend's own checks through the gateway, on the firmware in simavr; with the
# gateway's config loader, planner and job mapping, to plan what the pulses must show. The
# emulator on the wall clock: slow (about 40 s).
if(TARGET braccio-mega-sim)
  braccio_gateway_process_test(mega_gateway_test PACED
    LIBS ${BRACCIO_INTEGRATION_LIBS} braccio::server braccio::jobs braccio::firmware_link
    DEPENDS braccio-mega-sim braccio_firmware_avr)
endif()

# docs/bring-up.md's every sh block, run in order on the emulator (the guide's mega.yaml with
# emulator: {}): the first hour with a real arm, jobs at a tenth of the speed (about 60 s).
if(TARGET braccio-mega-sim)
  braccio_gateway_process_test(bring_up_guide_test PACED
    DEPENDS braccio braccio-mega-sim braccio_firmware_avr)
endif()

# The job journal: kill -9 mid-job and the restart, client keys across it, braccio replay.
braccio_gateway_process_test(journal_test DEPENDS braccio)

# Faults on demand (InjectFault): on the twin paced to the wall clock and on the firmware in
# simavr, each gateway on a config the test writes. About 60 s alone, paced to the wall clock.
if(TARGET braccio-mega-sim)
  braccio_gateway_process_test(fault_injection_test PACED DEPENDS braccio-mega-sim)
endif()

# The gateway's memory as a whole: 300 clients that never read, the gateway's RSS measured
# (limits.max_total_pending_bytes). About 10 s, most of it 2 GB of Pings through loopback.
braccio_gateway_process_test(memory_bound_test SLOW)

# GET /metrics and /healthz on the web port, behind a token (a twin gateway each).
braccio_gateway_process_test(monitoring_test)

# The braccio CLI's conventions: usage errors, strict numbers, file errors (no gateway needed).
braccio_gateway_process_test(cli_conventions_test DEPENDS braccio)

# The users' GoogleTest helper (braccio/client/testing.hpp) where it refuses or isolates.
braccio_gateway_process_test(client_testing_test LIBS braccio::client)

# Every binary's --version, and the Welcome's server_version, against braccio::version.
braccio_gateway_process_test(version_test
  LIBS ${BRACCIO_INTEGRATION_LIBS} braccio::version DEPENDS braccio)
