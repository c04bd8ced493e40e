# The Mega's firmware. Host side: the generator of the arm's constants, the link library the
# gateway shares (braccio::firmware_link), and the firmware's logic built for the host tests
# (braccio::firmware_logic). The AVR image itself is its own CMake project (avr/), built
# with avr-gcc when it is installed.

add_executable(braccio-fw-arm-constants tools/arm_constants_main.cpp)
target_link_libraries(braccio-fw-arm-constants PRIVATE braccio::model)
braccio_warnings(braccio-fw-arm-constants)

set(BRACCIO_FW_GENERATED_DIR ${CMAKE_CURRENT_BINARY_DIR}/generated)
set(BRACCIO_FW_ARM_HEADER ${BRACCIO_FW_GENERATED_DIR}/braccio_arm_constants.h)
add_custom_command(
  OUTPUT ${BRACCIO_FW_ARM_HEADER}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${BRACCIO_FW_GENERATED_DIR}
  COMMAND braccio-fw-arm-constants ${BRACCIO_ASSETS_DIR}/braccio.urdf ${BRACCIO_FW_ARM_HEADER}
  DEPENDS braccio-fw-arm-constants ${BRACCIO_ASSETS_DIR}/braccio.urdf
  COMMENT "Generating the firmware's arm constants from braccio.urdf")
add_custom_target(braccio_fw_arm_constants DEPENDS ${BRACCIO_FW_ARM_HEADER})

# The link's framing, CRC, VLQ and command table (shared with the AVR build), and the host's
# end of the link (HostLink: window, retransmission, health): what the gateway's MegaBackend
# speaks the link with, so both ends run the same code.
add_library(braccio_firmware_link core/link.cpp core/commands.cpp core/host_link.cpp)
add_library(braccio::firmware_link ALIAS braccio_firmware_link)
target_include_directories(braccio_firmware_link PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
braccio_warnings(braccio_firmware_link)

# The firmware's logic (queue, safety, floor guard, controller) on the host, for tests.
add_library(braccio_firmware_logic
  core/queue.cpp core/safety.cpp core/floor_guard.cpp core/controller.cpp)
add_library(braccio::firmware_logic ALIAS braccio_firmware_logic)
add_dependencies(braccio_firmware_logic braccio_fw_arm_constants)
target_include_directories(braccio_firmware_logic PUBLIC ${BRACCIO_FW_GENERATED_DIR})
target_link_libraries(braccio_firmware_logic PUBLIC braccio::firmware_link)
braccio_warnings(braccio_firmware_logic)


include(BraccioFirmware)
if(TARGET braccio_firmware_avr)
  # Test only (firmware/avr/CMakeLists.txt): M1 at most 120 degrees, for a firmware refusal.
  set(BRACCIO_FW_TEST_M1_120_ELF ${CMAKE_CURRENT_BINARY_DIR}/avr/braccio-firmware-test-m1-120.elf
      PARENT_SCOPE)
endif()

# The emulator needs the ELF and libsimavr; without either there is nothing to run.
find_package(PkgConfig)
if(TARGET braccio_firmware_avr AND PKG_CONFIG_FOUND)
  pkg_check_modules(BRACCIO_SIMAVR_PROBE QUIET simavr)
  if(BRACCIO_SIMAVR_PROBE_FOUND)
    add_subdirectory(sim)
  endif()
endif()
