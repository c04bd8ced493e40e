# backends: the Backend contract, the factory, and one folder per backend (twin/ on braccio::sim,
# mega/ on the firmware's link, braccio::firmware_link).
braccio_room(backends
  SOURCES
    src/backend.cpp
    src/backend_config.cpp
    src/backend_factory.cpp
    src/twin/twin_backend.cpp
    src/mega/mega_backend.cpp
    src/mega/mega_link.cpp
    src/mega/mega_link_running.cpp
    src/mega/serial_transport.cpp
    src/mega/device_open_diagnosis.cpp
    src/mega/system_device_facts.cpp
    src/mega/setpoint_streamer.cpp
    src/mega/link_report.cpp
    src/mega/cell_twin.cpp
    src/mega/shadow_twin.cpp
    src/mega/emulator_process.cpp
    src/mega/firmware_identity.cpp
    src/mega/serial_speed.cpp
    src/mega/harness_channel.cpp
  PUBLIC braccio::model braccio::cell_types braccio::yaml braccio::firmware_link
    braccio::harness_records Threads::Threads
  PRIVATE braccio::sim braccio::firmware_logic braccio::build_paths spdlog::spdlog)

