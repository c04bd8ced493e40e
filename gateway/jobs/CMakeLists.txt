# jobs: the job engine, the JobStore seam, supervision, and the JobSpec -> MotionRequest mapping.
find_package(spdlog REQUIRED)
add_library(braccio_jobs
  src/job_engine.cpp
  src/job_store.cpp
  src/supervision.cpp
  src/job_spec_mapping.cpp)
add_library(braccio::jobs ALIAS braccio_jobs)
target_include_directories(braccio_jobs PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(braccio_jobs
  PUBLIC braccio::api braccio::planning braccio::backends
  PRIVATE spdlog::spdlog)
braccio_warnings(braccio_jobs)
