# The gateway's benchmarks: executables that print their figures (not timed tests). Each starts
# a real braccio-gateway process and measures its peer in the same run; see each file's header.
#   braccio-rtt-bench      request round trip vs a raw TCP echo of the same bytes
#   braccio-fanout-bench   telemetry fan-out at 50 Hz to N clients vs mosquitto
#   braccio-cycle-bench    the lab report's worked task in sim seconds vs the lab report's 1 deg / 20 ms pacing
#   braccio-estop-bench    e-stop latency while the largest job is planned vs on an idle gateway
#   braccio-load-bench     200 mixed clients for a minute: checked (a CTest test, label slow) and
#                          measured (the e-stop's round trip under the load, memory, outcomes)
#   braccio-journal-bench  the job journal's cost per job: SubmitJob round trip and bytes on disk,
#                          in memory vs SQLite (synchronous NORMAL and FULL)
#   braccio-preflight-bench the Mega's preflight (dry run + judging) against the job's motion time
# Each finds the gateway and its configs (twin.yaml, twin-max.yaml) through braccio::build_paths.
foreach(_bench rtt fanout cycle estop load journal)
  add_executable(braccio-${_bench}-bench ${_bench}_bench.cpp)
  target_link_libraries(braccio-${_bench}-bench PRIVATE braccio::client braccio::api braccio::build_paths
                                                     Threads::Threads CLI11::CLI11)
  braccio_warnings(braccio-${_bench}-bench)
  add_dependencies(braccio-${_bench}-bench braccio-gateway)
endforeach()
# The cycle bench plans the same jobs locally to get the joint waypoints for the lab report's pacing.
target_link_libraries(braccio-cycle-bench PRIVATE braccio::server)
# The journal bench prints the WAL bound SqliteJobStore sets.
target_link_libraries(braccio-journal-bench PRIVATE braccio::journal)

if(BRACCIO_BUILD_TESTS)
  add_test(NAME gateway_load_test COMMAND braccio-load-bench --duration 60)
  set_tests_properties(gateway_load_test PROPERTIES LABELS "slow;load" TIMEOUT 300)
endif()

# braccio-preflight-bench: the Mega's preflight (a dry run on a twin of the cell) against the
# job's motion time, in process (no gateway).
add_executable(braccio-preflight-bench preflight_bench.cpp)
target_link_libraries(braccio-preflight-bench PRIVATE braccio::backends braccio::jobs braccio::build_paths
                                                      braccio::planning braccio::sim CLI11::CLI11)
braccio_warnings(braccio-preflight-bench)
