# backends: the Backend contract, the factory, and one folder per backend (twin/ on braccio::sim).
find_package(spdlog REQUIRED)
find_package(Threads REQUIRED)
add_library(braccio_backends
  src/backend.cpp
  src/backend_config.cpp
  src/backend_factory.cpp
  src/twin/twin_backend.cpp)
add_library(braccio::backends ALIAS braccio_backends)
target_include_directories(braccio_backends PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(braccio_backends
  PUBLIC braccio::model braccio::yaml Threads::Threads
  PRIVATE braccio::sim spdlog::spdlog)
braccio_warnings(braccio_backends)
