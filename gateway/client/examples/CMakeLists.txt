# The client library's example of a user's own GoogleTest suite (braccio/client/testing.hpp),
# built against braccio::client alone and run by CTest twice: on the twin, and on the firmware in
# simavr (without and with the twin's physics behind it) if the emulator is built. Each run's
# BRACCIO_BACKENDS picks its backends.
add_executable(client_example_pick_place_test pick_place_test.cpp)
target_link_libraries(client_example_pick_place_test PRIVATE braccio::client GTest::gtest
                                                             GTest::gtest_main)
braccio_warnings(client_example_pick_place_test)
add_dependencies(client_example_pick_place_test braccio-gateway)

add_test(NAME client_example_pick_place_twin COMMAND client_example_pick_place_test)
set_tests_properties(client_example_pick_place_twin PROPERTIES
  ENVIRONMENT "BRACCIO_GATEWAY=$<TARGET_FILE:braccio-gateway>;BRACCIO_BACKENDS=twin"
  LABELS integration
  TIMEOUT 300)

# braccio-mega-sim is made in firmware/, which the top level reads after gateway/: so the
# emulator's run is registered once the top level is read, when it is known whether it exists.
# Paced to the wall clock, it waits more than it computes, as the other mega-sim suites do.
function(braccio_client_example_mega_sim)
  if(TARGET braccio-mega-sim)
    add_test(NAME client_example_pick_place_emulator COMMAND client_example_pick_place_test)
    set_tests_properties(client_example_pick_place_emulator PROPERTIES
      ENVIRONMENT "BRACCIO_GATEWAY=$<TARGET_FILE:braccio-gateway>;BRACCIO_BACKENDS=mega-sim,mega-physics"
      LABELS "integration;slow"
      TIMEOUT 600)
  endif()
endfunction()
cmake_language(DEFER DIRECTORY ${CMAKE_SOURCE_DIR} CALL braccio_client_example_mega_sim)
