# The gateway's parts, one suite per concept.
braccio_add_test(gateway_test
  SOURCES framing_test.cpp planner_test.cpp
  LIBS braccio_gateway_core braccio_framing)
