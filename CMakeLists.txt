cmake_minimum_required(VERSION 3.25)
project(braccio_twin VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(BRACCIO_BUILD_TESTS "Build the test suites" ON)
option(BRACCIO_BUILD_BENCHMARKS "Build the benchmark executables" ON)
option(BRACCIO_CCACHE "Compile through ccache where it is installed" ON)

# ccache (Debian's, installed with the test packages): a rebuild of what did not change is a
# cache hit, in any checkout, since paths are hashed relative to the source tree (CI's clean
# checkout reuses what an earlier build of the same sources compiled).
if(BRACCIO_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  find_program(BRACCIO_CCACHE_PROGRAM ccache)
  if(BRACCIO_CCACHE_PROGRAM)
    set(CMAKE_CXX_COMPILER_LAUNCHER ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${PROJECT_SOURCE_DIR}
                                    CCACHE_NOHASHDIR=true ${BRACCIO_CCACHE_PROGRAM})
  endif()
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(BraccioWarnings)

# The single source of the arm's numbers; every executable and test reads it from here
# unless told otherwise.
set(BRACCIO_ASSETS_DIR ${CMAKE_CURRENT_SOURCE_DIR}/assets)

# The demo's machine has only what the gateway needs (scripts/install-deps gateway): without
# GoogleTest or the IK benchmark's peer, the tests or the benchmarks are left out, not an error.
if(BRACCIO_BUILD_TESTS)
  find_package(GTest QUIET)
  if(GTest_FOUND)
    enable_testing()
    include(GoogleTest)
  else()
    message(STATUS "GoogleTest not found: the tests are not built (scripts/install-deps installs it)")
    set(BRACCIO_BUILD_TESTS OFF)
  endif()
endif()
if(BRACCIO_BUILD_BENCHMARKS)
  find_package(orocos_kdl QUIET)
  if(NOT orocos_kdl_FOUND)
    message(STATUS "orocos-kdl not found: the benchmarks are not built (scripts/install-deps installs it)")
    set(BRACCIO_BUILD_BENCHMARKS OFF)
  endif()
endif()

add_subdirectory(twin)
add_subdirectory(proto)
add_subdirectory(gateway)
add_subdirectory(firmware)
# braccio::build_paths: where this build keeps its files and programs (after firmware/, whose
# ELF it names).
include(BraccioBuildPaths)
# braccio::version: the version and commit every binary reports.
include(BraccioVersion)
if(BRACCIO_BUILD_TESTS)
  add_subdirectory(tests)
endif()
