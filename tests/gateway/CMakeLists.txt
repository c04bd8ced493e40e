# The gateway's rooms, one suite per concept.
braccio_add_test(gateway_test
  SOURCES
    wire_frame_test.cpp
    planner_test.cpp
    planner_limits_test.cpp
    job_spec_mapping_test.cpp
    server_test.cpp
    job_engine_test.cpp
    plan_worker_test.cpp
    config_test.cpp
    hub_test.cpp
    mega_backend_test.cpp
  LIBS braccio::api braccio::planning braccio::backends braccio::jobs braccio::server)
