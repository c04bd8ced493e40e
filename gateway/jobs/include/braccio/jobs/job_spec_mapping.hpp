#pragma once
// The wire's JobSpec turned into the planner's MotionRequest (millimetres and degrees to metres
// and radians), and the planner's failures turned into the API's ErrorCode. What needs no arm
// is checked here, each error naming the API field path ("pick_place.pick.x_mm is NaN: ...").

#include "braccio/api.hpp"
#include "braccio/common/expected.hpp"
#include "braccio/planning/motion_request.hpp"
#include "braccio/planning/plan.hpp"

namespace braccio::gateway {

Expected<MotionRequest, v1::Error> to_motion_request(const v1::JobSpec& spec);

v1::ErrorCode to_error_code(PlanFailure failure);
v1::Error to_error(const PlanError& error);

ObjectKind to_object_kind(v1::ObjectKind kind);

}  // namespace braccio::gateway
