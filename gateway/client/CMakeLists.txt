# client: braccio::Client, what the CLI, the tests and users link to talk to a gateway.
find_package(Boost 1.74 REQUIRED)
find_package(Threads REQUIRED)
add_library(braccio_client src/client.cpp)
add_library(braccio::client ALIAS braccio_client)
target_include_directories(braccio_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(braccio_client PUBLIC braccio::api PRIVATE Boost::headers Threads::Threads)
braccio_warnings(braccio_client)
