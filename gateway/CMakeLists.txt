# The gateway, one folder and one library per room (each room's main header says what it owns
# and what it may call); rooms link only downward, and scripts/check-layering says so in CI:
#
#   apps -> server -> jobs -> planning -> (braccio::model)
#                  \      \-> backends -> (braccio::model, braccio::sim)
#                   \-> api (the wire)     client -> api
find_package(CLI11 REQUIRED)

add_subdirectory(api)
add_subdirectory(planning)
add_subdirectory(backends)
add_subdirectory(jobs)
add_subdirectory(server)
add_subdirectory(client)

add_executable(braccio-gateway apps/gateway_main.cpp)
target_link_libraries(braccio-gateway PRIVATE braccio::server braccio::backends CLI11::CLI11)
braccio_warnings(braccio-gateway)

add_executable(braccio apps/braccio_cli.cpp)
target_link_libraries(braccio PRIVATE braccio::client CLI11::CLI11)
braccio_warnings(braccio)

if(BRACCIO_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
