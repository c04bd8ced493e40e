# server: config, acceptor and assembly, hub, peers (TCP sessions), dispatch, telemetry.
braccio_room(server
  SOURCES
    src/config.cpp
    src/hub.cpp
    src/tcp_session.cpp
    src/dispatcher.cpp
    src/telemetry.cpp
    src/server.cpp
  PUBLIC braccio::jobs braccio::api braccio::backends Boost::headers Threads::Threads
  PRIVATE spdlog::spdlog)
