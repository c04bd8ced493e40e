braccio_add_test(firmware_logic_test
  SOURCES
    link_test.cpp
    commands_test.cpp
    arm_constants_test.cpp
    safety_test.cpp
    controller_test.cpp
  LIBS braccio::firmware_logic braccio::model)
