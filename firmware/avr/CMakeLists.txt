# The firmware image for the ATmega2560 (cmake/AvrToolchain.cmake), configured by
# cmake/BraccioFirmware.cmake from the main build with the generated arm header's directory.
cmake_minimum_required(VERSION 3.25)
project(braccio_firmware_avr CXX)

set(BRACCIO_FW_GENERATED_DIR "" CACHE PATH "Directory of braccio_arm_constants.h")
option(BRACCIO_WERROR "Treat warnings as errors" OFF)
set(core ${CMAKE_CURRENT_SOURCE_DIR}/../core)

set(sources
  main.cpp pulses.cpp uart.cpp soft_start.cpp
  ${core}/link.cpp ${core}/commands.cpp ${core}/queue.cpp ${core}/safety.cpp
  ${core}/floor_guard.cpp ${core}/controller.cpp)
set(mcu -mmcu=${BRACCIO_AVR_MCU})

# One firmware image from the sources, with the arm constants found in `constants_dir`.
function(braccio_firmware_image elf constants_dir)
  add_executable(${elf} ${sources})
  target_include_directories(${elf} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../include ${constants_dir})
  target_compile_definitions(${elf} PRIVATE F_CPU=${BRACCIO_AVR_F_CPU})
  # avr-gcc 5.4 defaults to C++98; gnu++14 is its newest complete dialect. No exceptions, RTTI
  # or thread-safe statics: there is no runtime for them.
  target_compile_options(${elf} PRIVATE ${mcu} -Os -std=gnu++14 -fno-exceptions
    -fno-rtti -fno-threadsafe-statics -ffunction-sections -fdata-sections
    -Wall -Wextra -Wshadow -Wconversion -Wold-style-cast -Wdouble-promotion)
  if(BRACCIO_WERROR)
    target_compile_options(${elf} PRIVATE -Werror)
  endif()
  target_link_options(${elf} PRIVATE ${mcu} -Wl,--gc-sections)
  target_link_libraries(${elf} PRIVATE m)
endfunction()

braccio_firmware_image(braccio-firmware.elf ${BRACCIO_FW_GENERATED_DIR})

# TEST ONLY, never flashed (the flash target takes braccio-firmware.elf): the same firmware
# with M1's upper limit at 120 degrees instead of the URDF's 180, so that the gateway's tests
# can make the firmware refuse a setpoint the gateway's own checks (the URDF's) let through.
# It identifies as this build's firmware (same version, same command table: identify names
# the protocol, not the limits), so the gateway drives it as it would the real one.
set(narrow_dir ${CMAKE_CURRENT_BINARY_DIR}/test-m1-120)
add_custom_command(
  OUTPUT ${narrow_dir}/braccio_arm_constants.h
  COMMAND ${CMAKE_COMMAND} -DIN=${BRACCIO_FW_GENERATED_DIR}/braccio_arm_constants.h
          -DOUT=${narrow_dir}/braccio_arm_constants.h -DM1_HIGH_CDEG=12000
          -P ${CMAKE_CURRENT_SOURCE_DIR}/narrow_limit.cmake
  DEPENDS ${BRACCIO_FW_GENERATED_DIR}/braccio_arm_constants.h
          ${CMAKE_CURRENT_SOURCE_DIR}/narrow_limit.cmake
  COMMENT "The test-only firmware's constants: M1 at most 120 degrees")
add_custom_target(braccio_fw_test_m1_120_constants DEPENDS ${narrow_dir}/braccio_arm_constants.h)
braccio_firmware_image(braccio-firmware-test-m1-120.elf ${narrow_dir})
add_dependencies(braccio-firmware-test-m1-120.elf braccio_fw_test_m1_120_constants)

add_custom_command(TARGET braccio-firmware.elf POST_BUILD
  COMMAND avr-objcopy -O ihex -R .eeprom braccio-firmware.elf braccio-firmware.hex
  COMMAND avr-size --mcu=${BRACCIO_AVR_MCU} -C braccio-firmware.elf
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
  BYPRODUCTS braccio-firmware.hex
  VERBATIM)
