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

find_package(CLI11 REQUIRED)
add_executable(braccio-mega-sim main.cpp)
target_link_libraries(braccio-mega-sim PRIVATE braccio::mega_sim CLI11::CLI11)
target_compile_definitions(braccio-mega-sim PRIVATE BRACCIO_FW_ELF="${BRACCIO_FW_ELF}")
add_dependencies(braccio-mega-sim braccio_firmware_avr)
braccio_warnings(braccio-mega-sim)

# The gateway's mega backend starts this program for `emulator:` (assets/config/mega-sim.yaml):
# building the gateway builds it, so that config runs with one command.
if(TARGET braccio-gateway)
  add_dependencies(braccio-gateway braccio-mega-sim)
endif()
