# Integration: a real braccio-gateway process, over TCP only.
braccio_add_test(gateway_integration_test
  SOURCES gateway_integration_test.cpp
  LIBS braccio::client braccio::api braccio::planning yaml-cpp
  LABELS integration slow)
target_compile_definitions(gateway_integration_test PRIVATE
  BRACCIO_GATEWAY_EXE="$<TARGET_FILE:braccio-gateway>"
  BRACCIO_TEST_CONFIG="${BRACCIO_ASSETS_DIR}/config/twin-max.yaml")
add_dependencies(gateway_integration_test braccio-gateway)
