#pragma once
// The wire's JobSpec turned into the planner's MotionRequest (millimetres and degrees to metres
// and radians), and the planner's failures turned into the API's ErrorCode. What needs no arm
// is checked here, each error naming the API field path ("pick_place.pick.x_mm is NaN: ...").
// And the cell's grasp state as the wire's, here because both the journal (jobs) and the
// telemetry (server) write it.

#include "braccio/api.hpp"
#include "braccio/common/cell_types.hpp"
#include "braccio/common/expected.hpp"
#include "braccio/planning/motion_request.hpp"
#include "braccio/planning/plan.hpp"

namespace braccio::gateway {

Expected<MotionRequest, v1::Error> to_motion_request(const v1::JobSpec& spec);

v1::ErrorCode to_error_code(PlanFailure failure);
v1::Error to_error(const PlanError& error);

ObjectKind to_object_kind(v1::ObjectKind kind);

v1::GraspState to_proto(GraspState grasp);  // kUnknown: GRASP_STATE_UNSPECIFIED

}  // namespace braccio::gateway
