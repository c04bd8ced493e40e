# server: config, acceptor and assembly, hub, peers (TCP and WebSocket sessions), dispatch,
# telemetry, the static files of web/.
find_package(OpenSSL REQUIRED)  # SHA-256 of the tokens, TLS
braccio_room(server
  SOURCES
    src/auth.cpp
    src/config.cpp
    src/hub.cpp
    src/memory_budget.cpp
    src/metrics.cpp
    src/outbound_queue.cpp
    src/session_peer.cpp
    src/tcp_session.cpp
    src/web_access.cpp
    src/web_session.cpp
    src/web_socket_peer.cpp
    src/http_session.cpp
    src/web_stream.cpp
    src/dispatcher.cpp
    src/telemetry.cpp
    src/server.cpp
  PUBLIC braccio::jobs braccio::api braccio::backends Boost::headers Threads::Threads
         OpenSSL::SSL OpenSSL::Crypto
  PRIVATE braccio::build_paths braccio::version spdlog::spdlog)
