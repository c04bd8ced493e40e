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

foreach(config ${BRACCIO_INTEGRATION_CONFIGS})
  if(config STREQUAL "twin-max")
    set(name gateway_integration_test)
  else()
    string(REPLACE "-" "_" suffix ${config})
    set(name gateway_integration_${suffix}_test)
  endif()
  add_executable(${name} gateway_integration_test.cpp)
  target_link_libraries(${name} PRIVATE ${BRACCIO_INTEGRATION_LIBS} GTest::gtest GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${BRACCIO_TESTS_DIR})
  braccio_warnings(${name})
  target_compile_definitions(${name} PRIVATE
    BRACCIO_GATEWAY_EXE="$<TARGET_FILE:braccio-gateway>"
    BRACCIO_TEST_CONFIG="${BRACCIO_ASSETS_DIR}/config/${config}.yaml")
  add_dependencies(${name} braccio-gateway)
  if(config STREQUAL "mega-physics")
    # The firmware in the loop: about 105 s alone, each test a gateway, an emulator and a twin.
    # Left out: the job-timing check (two jobs' durations within one frame). A job's clock starts
    # at its first played frame, but it ends when the measured arm arrives, and the status and
    # the harness's frames meet in wall time, so on a loaded machine the arrival moves by frames
    # (63 ms seen under ASan; on mega-sim, where the arrival is the firmware's own, it holds).
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
                         TEST_FILTER "-*TenMonitorsGetEveryEventWhileAnEleventhStallsAndTheJobTimingHolds*")
    braccio_label_discovered_tests(${name} LABELS integration slow)
  elseif(config MATCHES "^mega")
    # Paced to the wall clock, about 40 s alone: slow, out of the inner loop.
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
    braccio_label_discovered_tests(${name} LABELS integration slow)
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
    braccio_label_discovered_tests(${name} LABELS integration slow)
  endif()
endforeach()

# A suite of its own against real gateway processes: `name`.cpp linked with LIBS (default the
# integration libraries), told where braccio-gateway is (BRACCIO_GATEWAY_EXE) and the DEFINES,
# built after it and DEPENDS; labelled integration, with SLOW or PACED slow too, and with SLOW run
# one at a time (a suite that loads the machine); PACED waits on the wall clock beside others.
function(braccio_gateway_process_test name)
  cmake_parse_arguments(ARG "SLOW;PACED" "" "LIBS;DEFINES;DEPENDS" ${ARGN})
  if(NOT ARG_LIBS)
    set(ARG_LIBS ${BRACCIO_INTEGRATION_LIBS})
  endif()
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${BRACCIO_TESTS_DIR})
  braccio_warnings(${name})
  target_compile_definitions(${name} PRIVATE
    BRACCIO_GATEWAY_EXE="$<TARGET_FILE:braccio-gateway>" ${ARG_DEFINES})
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
    DEFINES
      BRACCIO_MEGA_SIM_EXE="$<TARGET_FILE:braccio-mega-sim>"
      BRACCIO_FW_TEST_M1_120_ELF="${BRACCIO_FW_TEST_M1_120_ELF}"
      BRACCIO_MEGA_SIM_CONFIG="${BRACCIO_ASSETS_DIR}/config/mega-sim.yaml"
      BRACCIO_ASSETS_DIR="${BRACCIO_ASSETS_DIR}"
    DEPENDS braccio-mega-sim braccio_firmware_avr)
endif()

# The job journal: kill -9 mid-job and the restart, client keys across it, braccio replay.
braccio_gateway_process_test(journal_test
  DEFINES BRACCIO_CLI_EXE="$<TARGET_FILE:braccio>" BRACCIO_ASSETS_DIR="${BRACCIO_ASSETS_DIR}"
  DEPENDS braccio)

# Faults on demand (InjectFault): on the twin paced to the wall clock and on the firmware in
# simavr, each gateway on a config the test writes. About 60 s alone, paced to the wall clock.
if(TARGET braccio-mega-sim)
  braccio_gateway_process_test(fault_injection_test PACED
    DEFINES BRACCIO_ASSETS_DIR="${BRACCIO_ASSETS_DIR}"
    DEPENDS braccio-mega-sim)
endif()

# The gateway's memory as a whole: 300 clients that never read, the gateway's RSS measured
# (limits.max_total_pending_bytes). About 10 s, most of it 2 GB of Pings through loopback.
braccio_gateway_process_test(memory_bound_test SLOW
  DEFINES BRACCIO_ASSETS_DIR="${BRACCIO_ASSETS_DIR}")

# The users' GoogleTest helper (braccio/client/testing.hpp) where it refuses or isolates.
braccio_gateway_process_test(client_testing_test LIBS braccio::client)
