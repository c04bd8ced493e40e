# The gateway, one folder and one library per room (each room's main header says what it owns
# and what it may call); rooms link only downward, and scripts/check-layering says so in CI:
#
#   apps -> server -> jobs -> planning -> (braccio::model)
#                  \      \-> backends -> (braccio::model, braccio::sim), harness -> (braccio::model)
#                   \-> api (the wire)     client -> api
#
# harness (the emulator's side-channel records) is a leaf: braccio-mega-sim links it too.
find_package(Boost 1.74 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(Threads REQUIRED)

# braccio_room(<room> SOURCES ... [PUBLIC ...] [PRIVATE ...]): the room's library braccio_<room>
# (alias braccio::<room>), with its headers in <room>/include.
function(braccio_room room)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC;PRIVATE" ${ARGN})
  add_library(braccio_${room} ${ARG_SOURCES})
  add_library(braccio::${room} ALIAS braccio_${room})
  target_include_directories(braccio_${room} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(braccio_${room} PUBLIC ${ARG_PUBLIC} PRIVATE ${ARG_PRIVATE})
  braccio_warnings(braccio_${room})
endfunction()

add_subdirectory(api)
add_subdirectory(harness)
add_subdirectory(planning)
add_subdirectory(backends)
add_subdirectory(jobs)
add_subdirectory(server)
add_subdirectory(client)

add_executable(braccio-gateway apps/gateway_main.cpp)
# spdlog::spdlog for its compiled-library mode: without it this file would instantiate the
# header-only registry, a second default logger beside the library's (seen with clang).
target_link_libraries(braccio-gateway PRIVATE braccio::server braccio::backends braccio::version CLI11::CLI11
                                              spdlog::spdlog)
braccio_warnings(braccio-gateway)

add_executable(braccio apps/braccio_cli.cpp apps/calibrate.cpp apps/cli_csv.cpp apps/cli_input.cpp
                       apps/journal_replay.cpp)
target_link_libraries(braccio PRIVATE braccio::client braccio::journal braccio::version CLI11::CLI11)
braccio_warnings(braccio)

if(BRACCIO_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
