# backends: the Backend contract, the factory, and one folder per backend (twin/ on braccio::sim).
braccio_room(backends
  SOURCES
    src/backend.cpp
    src/backend_config.cpp
    src/backend_factory.cpp
    src/twin/twin_backend.cpp
  PUBLIC braccio::model braccio::yaml Threads::Threads
  PRIVATE braccio::sim spdlog::spdlog)
