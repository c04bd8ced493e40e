# client: braccio::Client, what the CLI, the tests and users link to talk to a gateway.
find_package(OpenSSL REQUIRED)  # TLS to a gateway with listen.tls
braccio_room(client
  SOURCES src/client.cpp
  PUBLIC braccio::api
  PRIVATE Boost::headers Threads::Threads OpenSSL::SSL OpenSSL::Crypto)
