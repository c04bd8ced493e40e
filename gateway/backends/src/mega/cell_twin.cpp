#include "braccio/backends/mega/cell_twin.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>

#include "braccio/backends/twin/twin_backend.hpp"
#include "braccio/model/floor_guard.hpp"
#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/sim/sim_error.hpp"
#include "braccio/sim/twin_world.hpp"

namespace braccio::gateway {
namespace {

sim::ObjectSpec::Shape shape_of(SceneObject::Shape s) {
  return s == SceneObject::Shape::kBox ? sim::ObjectSpec::Shape::kBox
                                       : sim::ObjectSpec::Shape::kSphere;
}

const sim::ObjectSpec* first_of_shape(const sim::Scene& scene, sim::ObjectSpec::Shape shape) {
  for (const sim::ObjectSpec& o : scene.objects) {
    if (o.shape == shape) return &o;
  }
  return nullptr;
}

// The radius of a sphere about the shape's centre that holds it.
double bounding_radius(const model::Shape& shape) {
  switch (shape.kind) {
    case model::Shape::Kind::kBox:
      return 0.5 * shape.box_size.norm();
    case model::Shape::Kind::kCylinder:
      return std::hypot(shape.radius, 0.5 * shape.length);
    case model::Shape::Kind::kSphere:
      return shape.radius;
  }
  return 0.0;
}

double bounding_radius(const sim::ObjectSpec& o) {
  return o.shape == sim::ObjectSpec::Shape::kSphere ? 0.5 * o.diameter_m : 0.5 * o.size_m.norm();
}

double yaw_of(const Eigen::Isometry3d& X) {
  const Eigen::Matrix3d R = X.rotation();
  return std::atan2(R(1, 0), R(0, 0));
}

}  // namespace

sim::Scene cell_scene_of(const std::filesystem::path& cell_scene,
                         const std::filesystem::path& emulator_scene,
                         const std::filesystem::path& default_scene) {
  if (!cell_scene.empty()) return sim::load_scene(cell_scene);
  if (!emulator_scene.empty()) return sim::load_scene(emulator_scene);
  sim::Scene table_alone = sim::load_scene(default_scene);
  table_alone.objects.clear();
  table_alone.source += " (its table alone)";
  return table_alone;
}

CellTwin::CellTwin(const model::ArmModel& model, sim::Scene cell, sim::Scene templates)
    : model_(model), cell_(std::move(cell)), templates_(std::move(templates)) {
  const auto& links = model_.links();
  const auto& exempt = model_.floor_guard().exempt_links;
  is_finger_.assign(links.size(), false);
  for (int tip : model_.fingertip_links()) {
    // A fingertip is a frame on its finger: the finger is the link its joint hangs from.
    if (tip < 0) continue;
    const int joint = links[static_cast<std::size_t>(tip)].parent_joint;
    if (joint >= 0) {
      is_finger_[static_cast<std::size_t>(
          model_.joints()[static_cast<std::size_t>(joint)].parent_link)] = true;
    }
  }
  for (std::size_t i = 0; i < links.size(); ++i) {
    const bool rests = std::find(exempt.begin(), exempt.end(), static_cast<int>(i)) != exempt.end();
    if (!rests && !links[i].shapes.empty()) judged_links_.push_back(static_cast<int>(i));
  }
}

void CellTwin::judge_table(const model::JointPositions& q, std::vector<Eigen::Isometry3d>& X_WL,
                           BackendState& s) const {
  // The arm against the table top (z = 0).
  model::forward_kinematics(model_, q, X_WL);
  int worst = -1;
  double worst_z = std::numeric_limits<double>::infinity();
  for (int link : judged_links_) {
    const auto i = static_cast<std::size_t>(link);
    double lowest = std::numeric_limits<double>::infinity();
    for (const model::Shape& shape : model_.links()[i].shapes)
      lowest = std::min(lowest, model::lowest_point_z(shape, X_WL[i] * shape.X_LS));
    const double allowed = is_finger_[i] ? -kFingerPressM : kTableContactM;
    if (lowest < allowed && lowest < worst_z) {
      worst = link;
      worst_z = lowest;
    }
  }
  if (worst < 0) return;
  char text[160];
  const std::string& name = model_.links()[static_cast<std::size_t>(worst)].name;
  if (worst_z < 0.0) {
    std::snprintf(text, sizeof text, "the %s is %.1f mm below the table top", name.c_str(),
                  -worst_z * 1e3);
  } else {
    std::snprintf(text, sizeof text, "the %s touches the table (lowest point z = %.1f mm)",
                  name.c_str(), worst_z * 1e3);
  }
  s.healthy = false;
  s.fault = text;
}

std::vector<BackendState> CellTwin::kinematic_run(const sim::Scene& scene,
                                                  const DryRunRequest& request) const {
  // Nothing comes near an object: the physics could only say that the servos followed (the
  // plan is within their speed), so the arm is taken at its command, frame by frame, checked
  // as the twin checks a command, and the objects stay where they rest.
  std::vector<BackendState> states;
  const std::size_t frames =
      request.setpoints.size() + static_cast<std::size_t>(std::max(0, request.settle_frames));
  states.reserve(frames);
  std::vector<Eigen::Isometry3d> X_WL;
  model::ServoDegrees commanded = request.start;
  std::uint64_t executed_seq = 0;
  const double frame_s = scene.physics.servo_frame_s;
  for (std::size_t k = 0; k < frames; ++k) {
    BackendState s;
    if (k < request.setpoints.size()) {
      const Setpoint& sp = request.setpoints[k];
      auto q = model::servo_to_joints(model_, sp.servo_deg);
      std::optional<std::string> why;
      if (!q) {
        why = "joint_limit: " + q.error();
      } else if (auto v = model::check_floor(model_, *q)) {
        why = "below_floor: " + v->message;
        s.healthy = false;
        s.fault = "setpoint " + std::to_string(sp.seq) +
                  " would put the arm into the table: " + v->message;
      }
      if (why) {
        s.refusal = *why;
      } else {
        commanded = sp.servo_deg;
        executed_seq = sp.seq;
      }
    }
    const model::JointPositions q = *model::servo_to_joints(model_, commanded);
    s.time_s = static_cast<double>(k + 1) * frame_s;
    s.servo_frame = static_cast<std::int64_t>(k + 1);
    s.commanded = commanded;
    s.measured = commanded;
    s.executed_seq = executed_seq;
    s.queued = k < request.setpoints.size() ? request.setpoints.size() - k - 1 : 0;
    s.gripper_opening_m = 2.0 * q[model::kJointCount - 1];
    s.X_WG = model::gripper_centre_pose(model_, q);
    for (const sim::ObjectSpec& o : scene.objects)
      s.objects.push_back({o.name, o.X_WO, ObjectGrasp::kFree, false});
    if (s.healthy) judge_table(q, X_WL, s);
    states.push_back(std::move(s));
  }
  return states;
}

sim::Scene CellTwin::scene_with(const std::vector<SceneObject>& objects) const {
  sim::Scene scene = cell_;
  for (const SceneObject& added : objects) {
    const sim::ObjectSpec::Shape shape = shape_of(added.shape);
    const Eigen::Vector2d p_xy = added.X_WO.translation().head<2>();
    const bool already =
        std::any_of(cell_.objects.begin(), cell_.objects.end(), [&](const sim::ObjectSpec& o) {
          return o.shape == shape &&
                 (o.X_WO.translation().head<2>() - p_xy).norm() < kSameObjectWithinM;
        });
    if (already) continue;
    const sim::ObjectSpec* like = first_of_shape(cell_, shape);
    if (!like) like = first_of_shape(templates_, shape);
    if (!like) continue;  // the default scene has a ball and a box: never here
    sim::ObjectSpec o = *like;
    o.name = added.name.empty() ? like->name : added.name;
    while (std::any_of(scene.objects.begin(), scene.objects.end(),
                       [&](const sim::ObjectSpec& other) { return other.name == o.name; })) {
      o.name += "'";  // names are unique in a scene; the cell may have one elsewhere
    }
    if (!added.size_m.isZero()) {
      if (shape == sim::ObjectSpec::Shape::kSphere) {
        o.diameter_m = added.size_m.x();
      } else {
        o.size_m = added.size_m;
      }
    }
    o.X_WO = Eigen::Translation3d(p_xy.x(), p_xy.y(), o.half_height()) *
             Eigen::AngleAxisd(yaw_of(added.X_WO), Eigen::Vector3d::UnitZ());
    scene.objects.push_back(std::move(o));
  }
  return scene;
}

bool CellTwin::clear_of_objects(const sim::Scene& scene,
                                const std::vector<model::ServoDegrees>& poses) const {
  if (scene.objects.empty()) return true;
  std::vector<Eigen::Isometry3d> X_WL;
  for (const model::ServoDegrees& pose : poses) {
    const auto q = model::servo_to_joints(model_, pose);
    if (!q) return false;  // judged by the physics, which refuses it
    model::forward_kinematics(model_, *q, X_WL);
    for (std::size_t i = 0; i < model_.links().size(); ++i) {
      for (const model::Shape& shape : model_.links()[i].shapes) {
        const Eigen::Vector3d p = (X_WL[i] * shape.X_LS).translation();
        for (const sim::ObjectSpec& o : scene.objects) {
          const double gap =
              (p - o.X_WO.translation()).norm() - bounding_radius(shape) - bounding_radius(o);
          if (gap < kClearOfObjectsM) return false;
        }
      }
    }
  }
  return true;
}

std::vector<BackendState> CellTwin::dry_run(const DryRunRequest& request) const {
  std::vector<BackendState> states;
  auto start = model::servo_to_joints(model_, request.start);
  if (!start) {
    BackendState s;
    s.commanded = request.start;
    s.healthy = false;
    s.fault = "the dry run cannot start from the arm's pose: " + start.error();
    states.push_back(std::move(s));
    return states;
  }
  const sim::Scene scene = scene_with(request.objects);
  std::vector<model::ServoDegrees> poses{request.start};
  for (const Setpoint& sp : request.setpoints) poses.push_back(sp.servo_deg);
  if (clear_of_objects(scene, poses)) return kinematic_run(scene, request);
  std::unique_ptr<sim::TwinWorld> built;
  try {
    built = std::make_unique<sim::TwinWorld>(model_, scene, *start);
  } catch (const sim::SimError& e) {
    BackendState s;
    s.commanded = request.start;
    s.healthy = false;
    s.fault = std::string("the dry run cannot start: ") + e.what();
    states.push_back(std::move(s));
    return states;
  }
  sim::TwinWorld& world = *built;
  world.set_pacing(sim::Pacing::kAsFastAsPossible);

  const std::size_t frames =
      request.setpoints.size() + static_cast<std::size_t>(std::max(0, request.settle_frames));
  states.reserve(frames);
  std::vector<Eigen::Isometry3d> X_WL;
  std::uint64_t executed_seq = 0;
  for (std::size_t k = 0; k < frames; ++k) {
    std::string refusal;
    std::string into_table;  // a setpoint refused for putting a link into the table
    if (k < request.setpoints.size()) {
      const Setpoint& sp = request.setpoints[k];
      if (auto r = world.command_servo(sp.servo_deg)) {
        executed_seq = sp.seq;
      } else {
        refusal = std::string(sim::to_string(r.error().reason)) + ": " + r.error().message;
        if (r.error().reason == sim::CommandRefusal::Reason::kBelowFloor) {
          into_table = "setpoint " + std::to_string(sp.seq) +
                       " would put the arm into the table: " + r.error().message;
        }
      }
    }
    const sim::TwinState& ts = world.advance_frame();
    BackendState s;
    s.time_s = ts.sim_time_s;
    s.servo_frame = ts.frame;
    s.commanded = model::joints_to_servo(model_, ts.commanded);
    s.measured = model::joints_to_servo(model_, ts.measured);
    s.executed_seq = executed_seq;
    s.queued = k < request.setpoints.size() ? request.setpoints.size() - k - 1 : 0;
    s.gripper_opening_m = ts.gripper_opening_m;
    s.X_WG = ts.X_WG;
    for (const sim::ObjectState& o : ts.objects)
      s.objects.push_back({o.name, o.X_WO, o.grasp, false});
    s.healthy = ts.health.ok;
    s.fault = ts.health.fault;
    s.refusal = refusal;
    if (s.healthy && !into_table.empty()) {
      s.healthy = false;
      s.fault = into_table;
    }
    if (s.healthy) judge_table(ts.measured, X_WL, s);
    states.push_back(std::move(s));
  }
  return states;
}

}  // namespace braccio::gateway
