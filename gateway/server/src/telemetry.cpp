#include "braccio/server/telemetry.hpp"

#include <chrono>
#include <cmath>

#include "braccio/api/protocol.hpp"
#include "braccio/common/version.hpp"
#include "braccio/jobs/job_spec_mapping.hpp"
#include "braccio/model/servo_calibration.hpp"

namespace braccio::gateway {
namespace {

void set_pose(v1::PoseMm* out, const Eigen::Isometry3d& X) {
  const Eigen::Vector3d p = X.translation() * 1e3;
  const Eigen::Quaterniond q(X.rotation());
  out->set_x_mm(p.x());
  out->set_y_mm(p.y());
  out->set_z_mm(p.z());
  out->set_qw(q.w());
  out->set_qx(q.x());
  out->set_qy(q.y());
  out->set_qz(q.z());
}

}  // namespace

std::uint64_t unix_time_ns() {
  return static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                        std::chrono::system_clock::now().time_since_epoch())
                                        .count());
}

v1::BackendKind to_proto(BackendKind kind) {
  switch (kind) {
    case BackendKind::kTwin:
      return v1::BACKEND_KIND_TWIN;
    case BackendKind::kMega:
      return v1::BACKEND_KIND_MEGA;
  }
  return v1::BACKEND_KIND_UNSPECIFIED;
}

v1::FaultKind to_proto(FaultKind kind) {
  switch (kind) {
    case FaultKind::kLinkSilence:
      return v1::FAULT_KIND_LINK_SILENCE;
    case FaultKind::kLinkNoise:
      return v1::FAULT_KIND_LINK_NOISE;
    case FaultKind::kServoStall:
      return v1::FAULT_KIND_SERVO_STALL;
    case FaultKind::kObjectSlip:
      return v1::FAULT_KIND_OBJECT_SLIP;
    case FaultKind::kClear:
      return v1::FAULT_KIND_CLEAR;
  }
  return v1::FAULT_KIND_UNSPECIFIED;
}

std::optional<FaultKind> fault_kind_of(v1::FaultKind kind) {
  switch (kind) {
    case v1::FAULT_KIND_LINK_SILENCE:
      return FaultKind::kLinkSilence;
    case v1::FAULT_KIND_LINK_NOISE:
      return FaultKind::kLinkNoise;
    case v1::FAULT_KIND_SERVO_STALL:
      return FaultKind::kServoStall;
    case v1::FAULT_KIND_OBJECT_SLIP:
      return FaultKind::kObjectSlip;
    case v1::FAULT_KIND_CLEAR:
      return FaultKind::kClear;
    default:
      return std::nullopt;
  }
}

void fill_telemetry(const BackendState& s, v1::Telemetry& t) {
  t.set_sim_time_s(s.time_s);
  for (double d : s.commanded) t.add_commanded_servo_deg(d);
  if (s.measured) {
    for (double d : *s.measured) t.add_measured_servo_deg(d);
  }
  set_pose(t.mutable_gripper(), s.X_WG);
  // A closed gripper's opening is a rounding error either side of 0 (-9.9e-321 seen): 0.
  const double opening_mm = s.gripper_opening_m * 1e3;
  t.set_gripper_opening_mm(std::abs(opening_mm) < 1e-6 ? 0.0 : opening_mm);
  for (const ObjectReport& o : s.objects) {
    v1::ObjectTelemetry* ot = t.add_objects();
    ot->set_name(o.name);
    set_pose(ot->mutable_pose(), o.X_WO);
    ot->set_grasp(to_proto(o.grasp));
    ot->set_predicted(o.predicted);
  }
  t.mutable_health()->set_ok(s.healthy);
  t.mutable_health()->set_fault(s.fault);
  if (s.link) {
    v1::LinkHealth* l = t.mutable_health()->mutable_link();
    l->set_connected(s.link->connected);
    l->set_round_trip_ms(s.link->round_trip_s * 1e3);
    l->set_blocks_sent(s.link->blocks_sent);
    l->set_retransmitted(s.link->retransmitted);
    l->set_naks(s.link->naks);
    l->set_host_bad_blocks(s.link->host_bad_blocks);
    l->set_firmware_bad_blocks(s.link->firmware_bad_blocks);
    l->set_reconnects(s.link->reconnects);
    l->set_refused_setpoints(s.link->refused_setpoints);
    l->set_late_setpoints(s.link->late_setpoints);
    l->set_setpoints_ahead(s.link->setpoints_ahead);
  }
}

void fill_journal_health(const JobEngine& engine, v1::JournalHealth& out) {
  const JobEngine::JournalStatus s = engine.journal_status();
  out.set_enabled(s.space.has_value());
  if (!s.space) return;  // in memory: nothing to fill
  out.set_accepting(s.accepting);
  out.set_fault(s.fault);
  out.set_free_bytes(s.space->free_bytes);
  out.set_wal_bytes(s.space->wal_bytes);
  out.set_min_free_bytes(engine.options().min_free_bytes);
  out.set_unjournaled_jobs(static_cast<std::uint32_t>(s.unjournaled));
  out.set_retry_interval_s(engine.options().journal_retry_s);
}

v1::Welcome make_welcome(const model::ArmModel& model, const Backend& backend,
                         const MotionLimits& motion, const LimitsConfig& limits,
                         bool fault_injection) {
  v1::Welcome w;
  w.set_server_version(version::line("braccio-gateway"));
  w.set_protocol_version(kProtocolVersion);
  w.set_backend(to_proto(backend.kind()));
  w.set_backend_description(backend.description());
  const BackendCapabilities caps = backend.capabilities();
  w.mutable_capabilities()->set_measured_joints(caps.measured_joints);
  w.mutable_capabilities()->set_object_poses(caps.object_poses);
  w.mutable_capabilities()->set_grasp_state(caps.grasp_state);
  w.mutable_capabilities()->set_gripper_pose(caps.gripper_pose);
  w.mutable_capabilities()->set_predicted_object_poses(caps.predicted_object_poses);
  w.mutable_capabilities()->set_predicted_grasp_state(caps.predicted_grasp_state);
  w.mutable_capabilities()->set_preflight(caps.preflight);
  if (fault_injection) {
    for (FaultInjection::Kind k : backend.injectable_faults())
      w.mutable_capabilities()->add_injectable_faults(to_proto(k));
  }
  v1::Limits* l = w.mutable_limits();
  const model::ServoDegrees home = model::joints_to_servo(model, model.home());
  for (int i = 0; i < model::kJointCount; ++i) {
    const model::Joint& j = model.actuated_joint(i);
    const model::ServoRange r = model::servo_range(model, i);
    v1::JointLimit* jl = l->add_joints();
    jl->set_name(j.name);
    jl->set_channel(j.servo ? j.servo->channel : "M" + std::to_string(i + 1));
    jl->set_min_servo_deg(r.low_deg);
    jl->set_max_servo_deg(r.high_deg);
    jl->set_home_servo_deg(home[i]);
    jl->set_max_speed_deg_s(motion.max_speed_deg_s[i]);
    jl->set_max_accel_deg_s2(motion.max_accel_deg_s2[i]);
    jl->set_servo_offset_deg(model.servo_offsets_deg()[i]);
    if (j.servo) jl->set_urdf_zero_servo_deg(j.servo->urdf_zero_deg);
  }
  l->set_max_queue_depth(limits.max_queue_depth);
  l->set_max_frame_bytes(limits.max_frame_bytes);
  l->set_min_telemetry_rate_hz(kMinTelemetryRateHz);
  l->set_max_telemetry_rate_hz(kMaxTelemetryRateHz);
  l->set_max_pending_events(limits.max_pending_events);
  l->set_servo_frame_s(backend.servo_frame_s());
  l->set_max_trajectory_waypoints(limits.max_trajectory_waypoints);
  l->set_max_pending_bytes(limits.max_pending_bytes);
  l->set_hello_timeout_s(limits.hello_timeout_s);
  l->set_frame_timeout_s(limits.frame_timeout_s);
  l->set_max_job_duration_s(limits.max_job_duration_s);
  l->set_place_tolerance_mm(limits.place_tolerance_mm);
  const model::Workspace& ws = model.workspace();
  w.mutable_workspace()->set_radius_mm(ws.radius * 1e3);
  w.mutable_workspace()->set_cylinder_radius_mm(ws.cylinder_radius * 1e3);
  w.mutable_workspace()->set_cylinder_height_mm(ws.cylinder_height * 1e3);
  w.mutable_workspace()->set_floor_z_mm((model.floor_guard().table_z + model.floor_guard().margin) *
                                        1e3);
  for (const std::string& n : backend.object_names()) w.add_objects(n);
  w.set_pacing_factor(backend.pacing());
  for (const SceneObject& o : backend.scene_objects()) {
    v1::SceneObject* so = w.add_scene_objects();
    so->set_name(o.name);
    so->set_kind(o.shape == SceneObject::Shape::kBox ? v1::OBJECT_KIND_BOX : v1::OBJECT_KIND_BALL);
    so->set_size_x_mm(o.size_m.x() * 1e3);
    so->set_size_y_mm(o.size_m.y() * 1e3);
    so->set_size_z_mm(o.size_m.z() * 1e3);
    set_pose(so->mutable_pose(), o.X_WO);
    so->set_pick_z_mm(o.pick_z_m * 1e3);
  }
  return w;
}

}  // namespace braccio::gateway
