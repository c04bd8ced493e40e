# client: braccio::Client, what the CLI, the tests and users link to talk to a gateway.
braccio_room(client
  SOURCES src/client.cpp
  PUBLIC braccio::api
  PRIVATE Boost::headers Threads::Threads)
