# The job stores (in memory, and the SQLite journal) need only the api and SQLite (Debian
# libsqlite3-dev, CMake's FindSQLite3): their own library, so that the command line's replay
# reads a journal without linking the planner and the backends.
find_package(SQLite3 REQUIRED)
braccio_room(journal
  SOURCES
    src/job_store.cpp
    src/sqlite_job_store.cpp
  PUBLIC braccio::api
  PRIVATE SQLite::SQLite3)

# jobs: the job engine, the JobStore seam, supervision, the JobSpec -> MotionRequest mapping,
# and the named poses.
braccio_room(jobs
  SOURCES
    src/job_engine.cpp
    src/plan_worker.cpp
    src/supervision.cpp
    src/job_spec_mapping.cpp
    src/pose_book.cpp
  PUBLIC braccio::api braccio::journal braccio::planning braccio::backends
  PRIVATE spdlog::spdlog)
