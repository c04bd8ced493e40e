# What the tests share that is no room's: ChildProcess (child_process.hpp), the one launcher
# the gateway's and the emulator's test launchers are built on.
add_library(braccio_test_support STATIC child_process.cpp)
add_library(braccio::test_support ALIAS braccio_test_support)
target_include_directories(braccio_test_support PUBLIC ${BRACCIO_TESTS_DIR})
braccio_warnings(braccio_test_support)
