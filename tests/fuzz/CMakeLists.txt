# Fuzz targets (issue 8): fuzz_session (wire frames -> dispatcher, job engine, planner, fake
# backend), fuzz_planner (JobSpec -> mapping -> planner), fuzz_config (text -> config and scene
# loaders). With BRACCIO_FUZZ (the `sanitize` preset: clang, -fsanitize=fuzzer-no-link,address,
# undefined on everything) each links libFuzzer's main and scripts/fuzz runs it; otherwise it
# links replay_main.cpp. Either way its corpus and regressions are replayed as a CTest test.
option(BRACCIO_FUZZ "Link the fuzz targets with libFuzzer (clang only; the `sanitize` preset)" OFF)
if(BRACCIO_FUZZ AND NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "BRACCIO_FUZZ needs clang (libFuzzer), not ${CMAKE_CXX_COMPILER_ID}: "
                      "use `cmake --preset sanitize`")
endif()

find_package(spdlog REQUIRED)  # the session target turns the gateway's logging off

set(BRACCIO_FUZZ_DIR ${CMAKE_CURRENT_SOURCE_DIR})

# braccio_fuzz_target(<name> SOURCES ... LIBS ...)
function(braccio_fuzz_target name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} braccio::build_paths)
  target_include_directories(${name} PRIVATE ${BRACCIO_FUZZ_DIR} ${BRACCIO_FUZZ_DIR}/../gateway)
  braccio_warnings(${name})
  set(inputs ${BRACCIO_FUZZ_DIR}/corpus/${name})
  if(EXISTS ${BRACCIO_FUZZ_DIR}/regressions/${name})
    list(APPEND inputs ${BRACCIO_FUZZ_DIR}/regressions/${name})
  endif()
  if(BRACCIO_FUZZ)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
    # -runs=0: each input once, nothing new written to the corpus.
    add_test(NAME ${name}_replay COMMAND ${name} -runs=0 ${inputs})
  else()
    target_sources(${name} PRIVATE replay_main.cpp)
    add_test(NAME ${name}_replay COMMAND ${name} ${inputs})
  endif()
  set_tests_properties(${name}_replay PROPERTIES LABELS "fast;fuzz" TIMEOUT 300)
endfunction()

braccio_fuzz_target(fuzz_session
  SOURCES fuzz_session.cpp
  LIBS braccio::server braccio::jobs braccio::planning braccio::api spdlog::spdlog)

braccio_fuzz_target(fuzz_planner
  SOURCES fuzz_planner.cpp
  LIBS braccio::server braccio::jobs braccio::planning braccio::api)

braccio_fuzz_target(fuzz_config
  SOURCES fuzz_config.cpp
  LIBS braccio::server braccio::sim spdlog::spdlog)
