# The gateway's rooms, one suite per concept.
find_package(SQLite3 REQUIRED)  # the journal's tests read its file directly too
find_package(spdlog REQUIRED)  # auth_test reads what the gateway logs
# One executable per room, linked with that room and what it stands on, so that a change to
# the planner relinks the planner's tests and not the server's.
braccio_add_test(gateway_api_test
  SOURCES wire_frame_test.cpp
  LIBS braccio::api)

braccio_add_test(gateway_planning_test
  SOURCES planner_test.cpp planner_limits_test.cpp
  LIBS braccio::planning)

# The emulator's side-channel records: their layout tables against HARNESS_CHANNEL.md.
braccio_add_test(gateway_harness_test
  SOURCES harness_records_test.cpp
  LIBS braccio::harness_records)

braccio_add_test(gateway_backends_test
  SOURCES mega_backend_test.cpp device_open_diagnosis_test.cpp
  LIBS braccio::backends)

braccio_add_test(gateway_jobs_test
  SOURCES
    job_spec_mapping_test.cpp
    job_engine_test.cpp
    plan_worker_test.cpp
    sqlite_job_store_test.cpp
    journal_engine_test.cpp
  LIBS SQLite::SQLite3 braccio::api braccio::planning braccio::backends braccio::jobs)

braccio_add_test(gateway_server_test
  SOURCES
    server_test.cpp
    config_test.cpp
    hub_test.cpp
    outbound_queue_test.cpp
    memory_budget_test.cpp
  LIBS braccio::api braccio::backends braccio::jobs braccio::server)

braccio_add_test(web_session_test
  SOURCES web_session_test.cpp
  LIBS braccio::backends braccio::server)

# Roles, tokens and the brake on guessing, against a real Server on real sockets.
braccio_add_test(auth_test
  SOURCES auth_test.cpp
  LIBS braccio::backends braccio::server spdlog::spdlog)

# TLS on the TCP port (listen.tls), with certificates made by the openssl command line.
braccio_add_test(tls_test
  SOURCES tls_test.cpp client_tls_test.cpp
  LIBS braccio::backends braccio::server braccio::client)
add_dependencies(tls_test braccio)

# Preflight: the Mega backend's dry run on a twin copy of the cell, and the engine refusing
# what fails it (the real Bullet twin, the real planner).
braccio_add_test(preflight_test
  SOURCES preflight_test.cpp
  LIBS braccio::api braccio::planning braccio::backends braccio::jobs)

# The Mega's shadow twin: a real TwinWorld on its own thread following a planned pick's poses.
braccio_add_test(shadow_twin_test
  SOURCES shadow_twin_test.cpp
  LIBS braccio::planning braccio::sim braccio::backends)
