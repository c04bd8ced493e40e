# harness: the emulator's side-channel records and their codec (firmware/sim/HARNESS_CHANNEL.md),
# a leaf of its own because both ends build from it: the gateway's Mega backend and the harness
# in braccio-mega-sim, which links nothing else of the gateway.
add_library(braccio_harness_records src/records.cpp)
add_library(braccio::harness_records ALIAS braccio_harness_records)
target_include_directories(braccio_harness_records PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(braccio_harness_records PUBLIC braccio::model braccio::cell_types)
braccio_warnings(braccio_harness_records)
