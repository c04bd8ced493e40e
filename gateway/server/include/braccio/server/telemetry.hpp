#pragma once
// The backend's domain types as the API's messages: BackendState as Telemetry, the backend
// and the arm as Welcome. Millimetres and degrees on the wire; every enum mapping once (the grasp
// state's in jobs/job_spec_mapping.hpp, which the journal shares).

#include <cstdint>
#include <optional>

#include "braccio/api.hpp"
#include "braccio/backends/backend.hpp"
#include "braccio/jobs/job_engine.hpp"
#include "braccio/planning/motion_timing.hpp"
#include "braccio/server/config.hpp"

namespace braccio::gateway {

/// The wall clock, nanoseconds since the Unix epoch (telemetry and pongs are stamped with it).
std::uint64_t unix_time_ns();

v1::BackendKind to_proto(BackendKind kind);
v1::FaultKind to_proto(FaultKind kind);
/// The wire's fault kind as the cell's; nothing for UNSPECIFIED or a value this build lacks.
std::optional<FaultKind> fault_kind_of(v1::FaultKind kind);

/// The arm's part of a telemetry frame (the job, e-stop and queue fields are the server's).
void fill_telemetry(const BackendState& state, v1::Telemetry& out);

/// The journal's health as the engine sees it (Welcome.journal, Telemetry.journal); `enabled`
/// false for jobs in memory.
void fill_journal_health(const JobEngine& engine, v1::JournalHealth& out);

/// What a client learns on Hello: the backend, its pacing and what it measures, the limits, the
/// workspace, the scene's objects; with `fault_injection` (faults.injection), the faults the
/// backend can make on demand in Capabilities.injectable_faults (none otherwise).
v1::Welcome make_welcome(const model::ArmModel& model, const Backend& backend,
                         const MotionLimits& motion, const LimitsConfig& limits,
                         bool fault_injection = false);

}  // namespace braccio::gateway
