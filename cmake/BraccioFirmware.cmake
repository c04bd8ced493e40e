# The AVR image: firmware/avr as its own CMake project cross-compiled with avr-gcc (one
# project cannot have two C++ compilers), when the toolchain is installed. Gives
#   braccio_firmware_avr   the ELF and HEX, avr-size printed on every build
#   flash                  avrdude to BRACCIO_FLASH_PORT (never run by CI)
#   a CTest test           the flash and RAM budget
find_program(BRACCIO_AVR_GXX avr-g++)
if(NOT BRACCIO_AVR_GXX)
  message(STATUS "avr-g++ not found: the firmware image is not built (scripts/install-deps)")
  return()
endif()

include(ExternalProject)
set(BRACCIO_FW_AVR_DIR ${CMAKE_CURRENT_BINARY_DIR}/avr)
set(BRACCIO_FW_ELF ${BRACCIO_FW_AVR_DIR}/braccio-firmware.elf)
set(BRACCIO_FW_ELF ${BRACCIO_FW_ELF} PARENT_SCOPE)
ExternalProject_Add(braccio_firmware_avr
  SOURCE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/avr
  BINARY_DIR ${BRACCIO_FW_AVR_DIR}
  CMAKE_ARGS
    -G Ninja
    -DCMAKE_TOOLCHAIN_FILE=${PROJECT_SOURCE_DIR}/cmake/AvrToolchain.cmake
    -DCMAKE_BUILD_TYPE=MinSizeRel
    -DBRACCIO_FW_GENERATED_DIR=${BRACCIO_FW_GENERATED_DIR}
    -DBRACCIO_WERROR=${BRACCIO_WERROR}
  BUILD_ALWAYS ON
  INSTALL_COMMAND ""
  BUILD_BYPRODUCTS ${BRACCIO_FW_ELF}
  DEPENDS braccio_fw_arm_constants)

# Flashing a real Mega through its bootloader (stk500v2 at 115200, -D: it cannot chip-erase).
set(BRACCIO_FLASH_PORT "/dev/ttyACM0" CACHE STRING "Serial device of the Mega for `flash`")
find_program(BRACCIO_AVRDUDE avrdude)
add_custom_target(flash
  COMMAND ${BRACCIO_AVRDUDE} -p atmega2560 -c wiring -P ${BRACCIO_FLASH_PORT} -b 115200 -D
          -U flash:w:${BRACCIO_FW_ELF}:e
  DEPENDS braccio_firmware_avr
  USES_TERMINAL
  COMMENT "Flashing ${BRACCIO_FW_ELF} to the Mega on ${BRACCIO_FLASH_PORT}")

if(BRACCIO_BUILD_TESTS)
  find_program(BRACCIO_AVR_SIZE avr-size REQUIRED)
  add_test(NAME firmware_size_budget
    COMMAND ${CMAKE_COMMAND} -DELF=${BRACCIO_FW_ELF} -DAVR_SIZE=${BRACCIO_AVR_SIZE}
            -DFLASH_MAX=32768 -DRAM_MAX=2048
            -P ${PROJECT_SOURCE_DIR}/cmake/CheckFirmwareSize.cmake)
  set_tests_properties(firmware_size_budget PROPERTIES LABELS fast)
endif()
