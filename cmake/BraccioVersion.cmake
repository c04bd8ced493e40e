# braccio_version (twin/include/braccio/common/version.hpp): the project's version (project() in
# the top CMakeLists.txt) and the git commit the build was made from, for every binary's
# --version and the gateway's Welcome. The commit is read at each build, and the generated
# source rewritten only when it changed, so a new commit recompiles one file.
set(BRACCIO_VERSION_SOURCE ${PROJECT_BINARY_DIR}/version.cpp)
add_custom_target(braccio_version_stamp
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUTPUT=${BRACCIO_VERSION_SOURCE}
          -DVERSION=${PROJECT_VERSION} -P ${PROJECT_SOURCE_DIR}/cmake/WriteVersion.cmake
  BYPRODUCTS ${BRACCIO_VERSION_SOURCE}
  VERBATIM)
add_library(braccio_version ${BRACCIO_VERSION_SOURCE})
add_library(braccio::version ALIAS braccio_version)
add_dependencies(braccio_version braccio_version_stamp)
target_include_directories(braccio_version PUBLIC ${PROJECT_SOURCE_DIR}/twin/include)
braccio_warnings(braccio_version)
