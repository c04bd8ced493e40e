# server: config, acceptor and assembly, hub, peers (TCP and WebSocket sessions), dispatch,
# telemetry, the static files of web/.
find_package(OpenSSL REQUIRED)  # SHA-256 of the tokens, TLS
braccio_room(server
  SOURCES
    src/auth.cpp
    src/config.cpp
    src/hub.cpp
    src/memory_budget.cpp
    src/outbound_queue.cpp
    src/tcp_session.cpp
    src/web_access.cpp
    src/web_session.cpp
    src/web_session_plain.cpp
    src/web_session_tls.cpp
    src/dispatcher.cpp
    src/telemetry.cpp
    src/server.cpp
  PUBLIC braccio::jobs braccio::api braccio::backends Boost::headers Threads::Threads
         OpenSSL::SSL OpenSSL::Crypto
  PRIVATE spdlog::spdlog)
# The page's files, served by default from the source tree (web.root in the config overrides),
# and the shipped configs, which --config finds by name (twin, mega-sim, ...).
target_compile_definitions(braccio_server PUBLIC
  BRACCIO_DEFAULT_WEB_ROOT="${PROJECT_SOURCE_DIR}/web"
  BRACCIO_DEFAULT_CONFIG_DIR="${BRACCIO_ASSETS_DIR}/config")
