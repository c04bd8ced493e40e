# jobs: the job engine, the JobStore seam, supervision, and the JobSpec -> MotionRequest mapping.
braccio_room(jobs
  SOURCES
    src/job_engine.cpp
    src/plan_worker.cpp
    src/job_store.cpp
    src/supervision.cpp
    src/job_spec_mapping.cpp
  PUBLIC braccio::api braccio::planning braccio::backends
  PRIVATE spdlog::spdlog)
