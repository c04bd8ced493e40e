# The firmware image for the ATmega2560 (cmake/AvrToolchain.cmake), configured by
# cmake/BraccioFirmware.cmake from the main build with the generated arm header's directory.
cmake_minimum_required(VERSION 3.25)
project(braccio_firmware_avr CXX)

set(BRACCIO_FW_GENERATED_DIR "" CACHE PATH "Directory of braccio_arm_constants.h")
option(BRACCIO_WERROR "Treat warnings as errors" OFF)
set(core ${CMAKE_CURRENT_SOURCE_DIR}/../core)

add_executable(braccio-firmware.elf
  main.cpp pulses.cpp uart.cpp soft_start.cpp
  ${core}/link.cpp ${core}/commands.cpp ${core}/queue.cpp ${core}/safety.cpp
  ${core}/floor_guard.cpp ${core}/controller.cpp)
target_include_directories(braccio-firmware.elf PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR}/../include ${BRACCIO_FW_GENERATED_DIR})
set(mcu -mmcu=${BRACCIO_AVR_MCU})
target_compile_definitions(braccio-firmware.elf PRIVATE F_CPU=${BRACCIO_AVR_F_CPU})
# avr-gcc 5.4 defaults to C++98; gnu++14 is its newest complete dialect. No exceptions, RTTI
# or thread-safe statics: there is no runtime for them.
target_compile_options(braccio-firmware.elf PRIVATE ${mcu} -Os -std=gnu++14 -fno-exceptions
  -fno-rtti -fno-threadsafe-statics -ffunction-sections -fdata-sections
  -Wall -Wextra -Wshadow -Wconversion -Wold-style-cast -Wdouble-promotion)
if(BRACCIO_WERROR)
  target_compile_options(braccio-firmware.elf PRIVATE -Werror)
endif()
target_link_options(braccio-firmware.elf PRIVATE ${mcu} -Wl,--gc-sections)
target_link_libraries(braccio-firmware.elf PRIVATE m)

add_custom_command(TARGET braccio-firmware.elf POST_BUILD
  COMMAND avr-objcopy -O ihex -R .eeprom braccio-firmware.elf braccio-firmware.hex
  COMMAND avr-size --mcu=${BRACCIO_AVR_MCU} -C braccio-firmware.elf
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
  BYPRODUCTS braccio-firmware.hex
  VERBATIM)
