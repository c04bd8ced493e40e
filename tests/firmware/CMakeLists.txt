braccio_add_test(firmware_logic_test
  SOURCES
    link_test.cpp
    commands_test.cpp
    arm_constants_test.cpp
    safety_test.cpp
    controller_test.cpp
    host_link_test.cpp
  LIBS braccio::firmware_logic braccio::model)
# commands_test checks firmware/PROTOCOL.md against the command tables (ProtocolDocument).

# The Mega backend's setpoint streamer against the firmware's own controller, as HostLink is
# tested (here, not in tests/gateway: it includes the firmware's controller).
braccio_add_test(firmware_mega_streamer_test
  SOURCES mega_streamer_test.cpp
  LIBS braccio::backends braccio::firmware_logic)

if(TARGET braccio::mega_sim)
  braccio_add_test(firmware_sim_test
    SOURCES mega_sim_test.cpp
    LIBS braccio::mega_sim braccio::firmware_logic)
  add_dependencies(firmware_sim_test braccio_firmware_avr)
endif()

if(TARGET braccio-mega-sim)
  braccio_add_test(firmware_sim_process_test
    SOURCES mega_sim_pty_test.cpp
    LIBS braccio::firmware_link braccio::test_support)
  add_dependencies(firmware_sim_process_test braccio-mega-sim)
endif()

if(TARGET braccio::mega_sim_physics)
  # The twin behind the emulator: a few seconds of AVR time with physics per test, 5 s in all.
  # With the gateway's end of the side channel (HarnessChannel), read against the harness's.
  braccio_add_test(firmware_sim_physics_test
    SOURCES mega_sim_physics_test.cpp
    LIBS braccio::mega_sim_physics braccio::firmware_logic braccio::backends)
  add_dependencies(firmware_sim_physics_test braccio_firmware_avr)
endif()

if(TARGET braccio::mega_sim_physics)
  # The emulator's control records (faults on demand): codec, socket (the gateway's sender,
  # send_harness_control, to the harness's server), run-time link faults.
  braccio_add_test(firmware_harness_control_test
    SOURCES harness_control_test.cpp
    LIBS braccio::mega_sim_physics braccio::firmware_logic braccio::backends)
  add_dependencies(firmware_harness_control_test braccio_firmware_avr)
endif()
