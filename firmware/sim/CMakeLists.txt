# braccio-mega-sim: the firmware ELF in simavr, its UART0 on a pseudo-terminal.
find_package(PkgConfig REQUIRED)
pkg_check_modules(SIMAVR REQUIRED IMPORTED_TARGET simavr)

add_library(braccio_mega_sim mega_sim.cpp)
add_library(braccio::mega_sim ALIAS braccio_mega_sim)
add_dependencies(braccio_mega_sim braccio_fw_arm_constants)
target_include_directories(braccio_mega_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}
  PRIVATE ${BRACCIO_FW_GENERATED_DIR})
target_link_libraries(braccio_mega_sim PUBLIC PkgConfig::SIMAVR)
braccio_warnings(braccio_mega_sim)

# The twin behind the emulator (--scene): the firmware's pulses drive braccio::sim in lock-step
# with the AVR's clock; what it measures goes to the gateway on the side channel.
add_library(braccio_mega_sim_physics physics_coupling.cpp harness_channel_server.cpp)
add_library(braccio::mega_sim_physics ALIAS braccio_mega_sim_physics)
target_link_libraries(braccio_mega_sim_physics PUBLIC braccio::mega_sim braccio::sim
  braccio::harness_records PRIVATE braccio::firmware_link)
braccio_warnings(braccio_mega_sim_physics)

find_package(CLI11 REQUIRED)
add_executable(braccio-mega-sim main.cpp)
target_link_libraries(braccio-mega-sim PRIVATE braccio::build_paths braccio::version braccio::mega_sim braccio::mega_sim_physics
  CLI11::CLI11)
add_dependencies(braccio-mega-sim braccio_firmware_avr)
braccio_warnings(braccio-mega-sim)

# The gateway's mega backend starts this program for `emulator:` (assets/config/mega-sim.yaml):
# building the gateway builds it, so that config runs with one command.
if(TARGET braccio-gateway)
  add_dependencies(braccio-gateway braccio-mega-sim)
endif()

# The fidelity bench: the lab report's task on the twin and with the firmware in the loop.
if(BRACCIO_BUILD_BENCHMARKS)
  add_executable(braccio-fidelity-bench fidelity_bench.cpp)
  target_link_libraries(braccio-fidelity-bench PRIVATE braccio::build_paths braccio::mega_sim_physics braccio::planning
    braccio::firmware_link CLI11::CLI11)
  # SimHost: the host's end of the link on simulated time, shared with the firmware's tests.
  target_include_directories(braccio-fidelity-bench PRIVATE ${PROJECT_SOURCE_DIR}/tests/firmware)
  add_dependencies(braccio-fidelity-bench braccio_firmware_avr)
  braccio_warnings(braccio-fidelity-bench)
endif()
