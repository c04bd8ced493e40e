# client: braccio::Client, what the CLI, the tests and users link to talk to a gateway.
find_package(OpenSSL REQUIRED)  # TLS to a gateway with listen.tls
braccio_room(client
  SOURCES src/client.cpp
  PUBLIC braccio::api
  PRIVATE Boost::headers Threads::Threads OpenSSL::SSL OpenSSL::Crypto)

# Installed with the client library: braccio/client (client.hpp, and testing.hpp for users' own
# GoogleTest suites), the api room's headers and the generated braccio/v1/api.pb.h, and the three
# static libraries braccio::client links (braccio_client, braccio_api, braccio_proto). A user
# links them with protobuf, OpenSSL and Threads. No CMake package is exported yet: the rooms'
# include directories are build paths (braccio_room, proto/CMakeLists.txt).
include(GNUInstallDirs)
install(TARGETS braccio_client braccio_api braccio_proto
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/braccio/client DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/braccio)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/gateway/api/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY ${PROJECT_BINARY_DIR}/proto/gen/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
        FILES_MATCHING PATTERN "*.pb.h")

if(BRACCIO_BUILD_TESTS)
  add_subdirectory(examples)
endif()
