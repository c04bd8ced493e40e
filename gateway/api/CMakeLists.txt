# api: the wire (framing, protocol constants, Error, job-state helpers). Proto only.
add_library(braccio_api src/wire_frame.cpp src/job_states.cpp)
add_library(braccio::api ALIAS braccio_api)
target_include_directories(braccio_api PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(braccio_api PUBLIC braccio::proto)
braccio_warnings(braccio_api)
