# The gateway: server, sessions, job engine, planner, backends, config; the braccio-gateway
# and braccio executables; and the client library braccio::client.
find_package(Boost 1.74 REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(Threads REQUIRED)

# braccio_framing: varint length-delimited frames (shared by the server and the client).
add_library(braccio_framing src/framing.cpp)
target_include_directories(braccio_framing PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(braccio_framing PUBLIC braccio::proto)
braccio_warnings(braccio_framing)

# braccio_gateway_core: config, planner, job engine, backend interface, server and sessions.
add_library(braccio_gateway_core
  src/config.cpp
  src/spline.cpp
  src/planner.cpp
  src/job_engine.cpp
  src/server.cpp)
add_library(braccio::gateway_core ALIAS braccio_gateway_core)
target_include_directories(braccio_gateway_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(braccio_gateway_core
  PUBLIC braccio_framing braccio::model braccio::proto Boost::headers spdlog::spdlog Threads::Threads
  PRIVATE yaml-cpp)
target_compile_definitions(braccio_gateway_core PRIVATE
  BRACCIO_DEFAULT_SCENE="${BRACCIO_ASSETS_DIR}/scenes/default.yaml")
braccio_warnings(braccio_gateway_core)

# braccio_twin_backend: the Backend on the Bullet twin.
add_library(braccio_twin_backend src/twin_backend.cpp)
add_library(braccio::twin_backend ALIAS braccio_twin_backend)
target_link_libraries(braccio_twin_backend PUBLIC braccio_gateway_core PRIVATE braccio::sim)
braccio_warnings(braccio_twin_backend)

# braccio::client: what the CLI, the tests and users link to talk to a gateway.
add_library(braccio_client src/client.cpp)
add_library(braccio::client ALIAS braccio_client)
target_include_directories(braccio_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(braccio_client PUBLIC braccio::proto PRIVATE braccio_framing Boost::headers Threads::Threads)
braccio_warnings(braccio_client)

add_executable(braccio-gateway apps/gateway_main.cpp)
target_link_libraries(braccio-gateway PRIVATE braccio::twin_backend braccio_gateway_core CLI11::CLI11)
braccio_warnings(braccio-gateway)

add_executable(braccio apps/braccio_cli.cpp)
target_link_libraries(braccio PRIVATE braccio::client CLI11::CLI11)
braccio_warnings(braccio)

if(BRACCIO_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
