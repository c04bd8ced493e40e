#pragma once
// Helpers on the API's job enums, written once for the server and the clients.

#include "braccio/api.hpp"

namespace braccio::gateway {

/// True for SUCCEEDED, FAILED, CANCELLED, REJECTED, INTERRUPTED: the job will not change again.
bool is_final(v1::JobState state);
/// "QUEUED", "RUNNING", ... ("UNSPECIFIED" for anything else).
const char* to_string(v1::JobState state);
/// Which of the JobSpec's kinds is set (JOB_KIND_UNSPECIFIED for none).
v1::JobKind kind_of(const v1::JobSpec& spec);

}  // namespace braccio::gateway
