# server: config, acceptor and assembly, hub, peers (TCP sessions), dispatch, telemetry.
find_package(Boost 1.74 REQUIRED)
find_package(spdlog REQUIRED)
find_package(Threads REQUIRED)
add_library(braccio_server
  src/config.cpp
  src/hub.cpp
  src/tcp_session.cpp
  src/dispatcher.cpp
  src/telemetry.cpp
  src/server.cpp)
add_library(braccio::server ALIAS braccio_server)
target_include_directories(braccio_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(braccio_server
  PUBLIC braccio::jobs braccio::api braccio::backends Boost::headers Threads::Threads
  PRIVATE spdlog::spdlog)
braccio_warnings(braccio_server)
