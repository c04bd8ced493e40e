# backends: the Backend contract, the factory, and one folder per backend (twin/ on braccio::sim,
# mega/ on the firmware's link, braccio::firmware_link).
braccio_room(backends
  SOURCES
    src/backend.cpp
    src/backend_config.cpp
    src/backend_factory.cpp
    src/twin/twin_backend.cpp
    src/mega/mega_backend.cpp
    src/mega/cell_twin.cpp
    src/mega/shadow_twin.cpp
    src/mega/emulator_process.cpp
    src/mega/firmware_identity.cpp
    src/mega/serial_speed.cpp
  PUBLIC braccio::model braccio::yaml braccio::firmware_link Threads::Threads
  PRIVATE braccio::sim braccio::firmware_logic spdlog::spdlog)
# The emulator the mega backend starts for `emulator:` (assets/config/mega-sim.yaml): the
# build's braccio-mega-sim, where this build has one (firmware/sim needs gcc-avr and simavr).
target_compile_definitions(braccio_backends PRIVATE
  BRACCIO_MEGA_SIM_EXE="$<$<TARGET_EXISTS:braccio-mega-sim>:$<TARGET_FILE:braccio-mega-sim>>")

# The emulator's side channel (firmware/sim/HARNESS_CHANNEL.md): the record's codec and the
# gateway's reader, in a library of its own because braccio-mega-sim writes the same record.
add_library(braccio_harness_channel src/mega/harness_channel.cpp)
add_library(braccio::harness_channel ALIAS braccio_harness_channel)
target_include_directories(braccio_harness_channel PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(braccio_harness_channel PUBLIC braccio::model Threads::Threads)
braccio_warnings(braccio_harness_channel)
target_link_libraries(braccio_backends PRIVATE braccio::harness_channel)
