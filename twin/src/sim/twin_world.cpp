#include "braccio/sim/twin_world.hpp"

#include <BulletCollision/CollisionDispatch/btSphereBoxCollisionAlgorithm.h>
#include <BulletDynamics/Featherstone/btMultiBodyConstraintSolver.h>
#include <BulletDynamics/Featherstone/btMultiBodyGearConstraint.h>
#include <BulletDynamics/Featherstone/btMultiBodyJointLimitConstraint.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>

#include "arm_multibody.hpp"
#include "braccio/common/cell_types.hpp"
#include "braccio/model/floor_guard.hpp"
#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/model/units.hpp"
#include "braccio/sim/grasp_monitor.hpp"
#include "servo_actuator.hpp"

namespace braccio::sim {

const char* to_string(CommandRefusal::Reason reason) {
  switch (reason) {
    case CommandRefusal::Reason::kNonFinite:
      return "non_finite";
    case CommandRefusal::Reason::kJointLimit:
      return "joint_limit";
    case CommandRefusal::Reason::kBelowFloor:
      return "below_floor";
    case CommandRefusal::Reason::kFaulted:
      return "faulted";
    case CommandRefusal::Reason::kUnknownObject:
      return "unknown_object";
    case CommandRefusal::Reason::kOutOfRange:
      return "out_of_range";
  }
  return "unknown";
}

namespace {

// A contact point closer than this counts as touching; Bullet also keeps speculative points a
// few millimetres apart, which are not contacts yet.
constexpr double kTouchDistance = 1e-4;
// Beyond these a body has blown up: the arm cannot throw anything this fast or this far.
constexpr double kMaxObjectSpeed = 50.0;        // m/s
constexpr double kMaxObjectSpin = 2000.0;       // rad/s
constexpr double kMaxObjectDistance = 10.0;     // m from the base
constexpr double kMaxJointRateFactor = 10.0;    // x rated speed
constexpr double kShapeMargin = 0.001;          // m, see arm_multibody.cpp
constexpr double kStopBeyondRangeRad = 0.0175;  // 1 degree: mechanical stops past the servo range
constexpr double kStopBeyondRangeM = 0.0005;    // 0.5 mm for the finger pads
// The gripper counts as opening when its command is this much wider than its position.
constexpr double kOpeningSlack = 0.0005;  // m

const char* channel_name(int i) {
  static const char* const kNames[] = {"M1 (base)",        "M2 (shoulder)",   "M3 (elbow)",
                                       "M4 (wrist pitch)", "M5 (wrist roll)", "M6 (gripper)"};
  return kNames[i];
}

std::string format_time(double t) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3f s", t);
  return buf;
}

struct SimObject {
  std::unique_ptr<btCollisionShape> shape;
  std::unique_ptr<btRigidBody> body;
  GraspMonitor monitor;
  double peak_penetration_m = 0.0;
};

}  // namespace

struct TwinWorld::Impl {
  const model::ArmModel& model;
  Scene scene;
  int steps_per_frame = 20;

  // Declaration order is destruction order reversed: the world goes first, while everything it
  // points to is still alive.
  std::unique_ptr<btDefaultCollisionConfiguration> collision_config;
  std::unique_ptr<btCollisionDispatcher> dispatcher;
  std::unique_ptr<btCollisionAlgorithmCreateFunc> sphere_box, box_sphere;
  std::unique_ptr<btBroadphaseInterface> broadphase;
  std::unique_ptr<btMultiBodyConstraintSolver> solver;
  std::unique_ptr<btCollisionShape> table_shape, floor_shape;
  std::unique_ptr<btRigidBody> table, floor;
  std::vector<SimObject> objects;
  ArmMultiBody arm;
  std::vector<std::unique_ptr<ServoActuator>> servos;  // per model joint or null
  // A mechanical stop, in the solver only while its joint is near it (a far stop's rows are
  // solved to zero every iteration: a tenth of the step's cost).
  struct Stop {
    std::unique_ptr<btMultiBodyJointLimitConstraint> constraint;
    int link = -1;
    double lower = 0.0, upper = 0.0;  // the stop's positions
    double engage = 0.0;              // in the solver within this distance of a stop
    bool in_world = false;
  };
  std::vector<Stop> stops;
  std::unique_ptr<btMultiBodyGearConstraint> gear;
  std::unique_ptr<btMultiBodyDynamicsWorld> world;

  std::vector<btMatrix3x3> previous_basis;  // each arm collider's last basis (Bullet link + 1)
  std::array<int, model::kJointCount> actuated_link{};  // Bullet link of M1..M6
  int finger_links[2] = {-1, -1};                       // model links of the two pads
  int right_finger_joint = -1;
  Eigen::Isometry3d X_HG = Eigen::Isometry3d::Identity();  // gripper centre in its parent link
  int gripper_parent_link = -1;

  model::JointPositions pending = model::JointPositions::Zero();
  bool has_pending = false;
  TwinState state;
  std::int64_t step_count = 0;
  bool faulted = false;
  double servo_power = 1.0;
  // Per model joint: stalled by stall_servo() (its servo's target frozen), until clear_faults().
  std::vector<bool> stalled_joint;
  std::array<bool, model::kJointCount> stalled_servo{};

  Pacing pacing = Pacing::kAsFastAsPossible;
  double pace_speed = 1.0;
  std::chrono::steady_clock::time_point pace_wall_start;
  double pace_sim_start = 0.0;

  Impl(const model::ArmModel& m, const Scene& s, const model::JointPositions& initial);
  std::optional<CommandRefusal> check(const model::JointPositions& q) const;
  void latch(const model::JointPositions& q);
  void step();
  void carry_anchored_contacts();
  std::optional<std::string> health_problem() const;
  void set_friction(std::size_t object, double friction);
  void read_state();
  std::vector<Eigen::Isometry3d> link_poses() const;
};

TwinWorld::Impl::Impl(const model::ArmModel& m, const Scene& s,
                      const model::JointPositions& initial)
    : model(m), scene(s), steps_per_frame(s.physics.steps_per_frame()) {
  if (auto refusal = check(initial)) throw SimError("initial pose: " + refusal->message);

  collision_config = std::make_unique<btDefaultCollisionConfiguration>();
  dispatcher = std::make_unique<btCollisionDispatcher>(collision_config.get());
  // Sphere on box by its closed form: GJK lets a sphere sink into a box unreported.
  sphere_box = std::make_unique<btSphereBoxCollisionAlgorithm::CreateFunc>();
  box_sphere = std::make_unique<btSphereBoxCollisionAlgorithm::CreateFunc>();
  box_sphere->m_swapped = true;
  dispatcher->registerCollisionCreateFunc(SPHERE_SHAPE_PROXYTYPE, BOX_SHAPE_PROXYTYPE,
                                          sphere_box.get());
  dispatcher->registerCollisionCreateFunc(BOX_SHAPE_PROXYTYPE, SPHERE_SHAPE_PROXYTYPE,
                                          box_sphere.get());
  broadphase = std::make_unique<btDbvtBroadphase>();
  solver = std::make_unique<btMultiBodyConstraintSolver>();
  world = std::make_unique<btMultiBodyDynamicsWorld>(dispatcher.get(), broadphase.get(),
                                                     solver.get(), collision_config.get());
  world->setGravity(to_bt(scene.physics.gravity_m_s2));
  btContactSolverInfo& info = world->getSolverInfo();
  info.m_numIterations = scene.physics.solver_iterations;
  info.m_solverMode |= SOLVER_USE_2_FRICTION_DIRECTIONS;
  info.m_timeStep = scene.physics.step_s;
  info.m_leastSquaresResidualThreshold = scene.physics.solver_residual_threshold;

  // Table (top face at z = 0) and the floor under it, so a dropped object comes to rest.
  const Eigen::Vector3d half_table = 0.5 * scene.table.size_m;
  table_shape = std::make_unique<btBoxShape>(to_bt(half_table));
  table_shape->setMargin(kShapeMargin);
  table = std::make_unique<btRigidBody>(0.0, nullptr, table_shape.get());
  table->setWorldTransform(
      btTransform(btQuaternion::getIdentity(), btVector3(0, 0, -half_table.z())));
  table->setFriction(scene.table.friction);
  table->setRestitution(0.0);
  table->setUserIndex(kTagTable);
  world->addRigidBody(table.get());
  floor_shape = std::make_unique<btStaticPlaneShape>(btVector3(0, 0, 1), -scene.table.height_m);
  floor = std::make_unique<btRigidBody>(0.0, nullptr, floor_shape.get());
  floor->setFriction(scene.table.friction);
  floor->setUserIndex(kTagTable);
  world->addRigidBody(floor.get());

  objects.resize(scene.objects.size());
  for (std::size_t i = 0; i < scene.objects.size(); ++i) {
    const ObjectSpec& spec = scene.objects[i];
    SimObject& o = objects[i];
    if (spec.shape == ObjectSpec::Shape::kSphere) {
      o.shape = std::make_unique<btSphereShape>(0.5 * spec.diameter_m);
    } else {
      o.shape = std::make_unique<btBoxShape>(to_bt(Eigen::Vector3d(0.5 * spec.size_m)));
      o.shape->setMargin(kShapeMargin);
    }
    btVector3 inertia(0, 0, 0);
    o.shape->calculateLocalInertia(spec.mass_kg, inertia);
    btRigidBody::btRigidBodyConstructionInfo ci(spec.mass_kg, nullptr, o.shape.get(), inertia);
    ci.m_friction = spec.friction;
    ci.m_rollingFriction = spec.rolling_friction;
    ci.m_spinningFriction = spec.spinning_friction;
    ci.m_restitution = 0.0;
    ci.m_startWorldTransform = to_bt(spec.X_WO);
    o.body = std::make_unique<btRigidBody>(ci);
    if (spec.friction_anchor) {
      o.body->setCollisionFlags(o.body->getCollisionFlags() |
                                btCollisionObject::CF_HAS_FRICTION_ANCHOR);
    }
    // Never asleep: a sleeping object would hide drift, and wake-up order is one more state.
    o.body->setActivationState(DISABLE_DEACTIVATION);
    o.body->setUserIndex(kTagObject);
    o.body->setUserIndex2(static_cast<int>(i));
    world->addRigidBody(o.body.get());
  }

  arm = build_arm(model, scene.arm, initial, *world);
  previous_basis.assign(static_cast<std::size_t>(arm.body->getNumLinks() + 1),
                        btMatrix3x3::getIdentity());
  carry_anchored_contacts();  // no contacts yet: records every link's basis

  // Servos on every actuated joint and on the mirror finger (it has its own pad and force),
  // limits on every moving joint, and the gear that makes the fingers move as one.
  const auto& joints = model.joints();
  servos.resize(joints.size());
  for (std::size_t j = 0; j < joints.size(); ++j) {
    const model::Joint& joint = joints[j];
    const int link = arm.joint_link[j];
    if (link < 0 || joint.type == model::JointType::kFixed) continue;
    // The mechanical stops sit just outside the servo's range, as on the arm: a servo sent to
    // the end of its range (IK solutions often are) then never leans on the stop, whose
    // constraint, engaged and released step by step, jolts the hand (0.8 mm of ball
    // penetration in one step, seen here).
    const double stop =
        joint.type == model::JointType::kRevolute ? kStopBeyondRangeRad : kStopBeyondRangeM;
    Stop& mechanical = stops.emplace_back();
    mechanical.lower = joint.lower - stop;
    mechanical.upper = joint.upper + stop;
    mechanical.link = link;
    mechanical.engage = 0.5 * stop;  // half-way from the servo's range end to the stop
    mechanical.constraint = std::make_unique<btMultiBodyJointLimitConstraint>(
        arm.body.get(), link, mechanical.lower, mechanical.upper);
    if (joint.actuated_index >= 0 || joint.mimic_of >= 0) {
      const model::Joint& driver =
          joint.actuated_index >= 0 ? joint : joints[static_cast<std::size_t>(joint.mimic_of)];
      servos[j] = std::make_unique<ServoActuator>(*arm.body, link, joint,
                                                  driver.servo->max_acceleration, scene.physics);
      world->addMultiBodyConstraint(&servos[j]->motor());
    }
    if (joint.actuated_index >= 0)
      actuated_link[static_cast<std::size_t>(joint.actuated_index)] = link;
    const bool mirror_finger =
        joint.mimic_of >= 0 &&
        joints[static_cast<std::size_t>(joint.mimic_of)].actuated_index == model::kGripper;
    if (joint.actuated_index == model::kGripper) finger_links[0] = joint.child_link;
    if (mirror_finger) {
      finger_links[1] = joint.child_link;
      right_finger_joint = static_cast<int>(j);
      if (joint.mimic_offset != 0.0) throw SimError("the gear needs a mimic offset of 0");
      const int master = arm.joint_link[static_cast<std::size_t>(joint.mimic_of)];
      // Gear row: qdot_master + ratio * qdot_mirror = 0, so ratio = -1 / multiplier.
      gear = std::make_unique<btMultiBodyGearConstraint>(
          arm.body.get(), master, arm.body.get(), link, btVector3(0, 0, 0), btVector3(0, 0, 0),
          btMatrix3x3::getIdentity(), btMatrix3x3::getIdentity());
      gear->setGearRatio(-1.0 / joint.mimic_multiplier);
      gear->setErp(0.1);  // pulls the fingers back in step if the solver leaves them apart
      gear->setMaxAppliedImpulse(100.0);
      world->addMultiBodyConstraint(gear.get());
    }
  }
  if (finger_links[0] < 0 || finger_links[1] < 0) {
    throw SimError("the model has no gripper joint with a mimic finger");
  }
  const int g = model.gripper_centre_link();
  const model::Joint& gj =
      joints[static_cast<std::size_t>(model.links()[static_cast<std::size_t>(g)].parent_joint)];
  X_HG = gj.X_PJ;
  gripper_parent_link = gj.parent_link;

  stalled_joint.assign(joints.size(), false);
  state.commanded = initial;
  state.objects.resize(objects.size());
  for (std::size_t i = 0; i < objects.size(); ++i) state.objects[i].name = scene.objects[i].name;
  read_state();
}

std::optional<CommandRefusal> TwinWorld::Impl::check(const model::JointPositions& q) const {
  using R = CommandRefusal::Reason;
  if (faulted) return CommandRefusal{R::kFaulted, "the twin has faulted: " + state.health.fault};
  for (int i = 0; i < model::kJointCount; ++i) {
    if (!std::isfinite(q[i])) {
      return CommandRefusal{R::kNonFinite, std::string(channel_name(i)) + " is " +
                                               (std::isnan(q[i]) ? "NaN" : "infinite") +
                                               "; every joint needs a finite position"};
    }
  }
  if (auto why = model::check_joint_limits(model, q)) return CommandRefusal{R::kJointLimit, *why};
  if (auto v = model::check_floor(model, q)) return CommandRefusal{R::kBelowFloor, v->message};
  return std::nullopt;
}

void TwinWorld::Impl::latch(const model::JointPositions& q) {
  const std::vector<double> positions = model::all_joint_positions(model, q);
  for (std::size_t j = 0; j < servos.size(); ++j) {
    if (servos[j] && !stalled_joint[j]) servos[j]->set_target(positions[j]);
  }
  state.commanded = q;
}

std::optional<std::string> TwinWorld::Impl::health_problem() const {
  char buf[200];
  for (std::size_t i = 0; i < objects.size(); ++i) {
    const btRigidBody& b = *objects[i].body;
    const Eigen::Vector3d p = to_eigen(b.getWorldTransform().getOrigin());
    const Eigen::Vector3d v = to_eigen(b.getLinearVelocity());
    const Eigen::Vector3d w = to_eigen(b.getAngularVelocity());
    const char* name = scene.objects[i].name.c_str();
    if (!p.allFinite() || !v.allFinite() || !w.allFinite()) {
      std::snprintf(buf, sizeof buf, "%s: position or velocity is not finite", name);
      return buf;
    }
    if (v.norm() > kMaxObjectSpeed || w.norm() > kMaxObjectSpin || p.norm() > kMaxObjectDistance) {
      std::snprintf(buf, sizeof buf,
                    "%s blew up: %.3g m/s, %.3g rad/s, %.3g m from the base (limits %.0f m/s, "
                    "%.0f rad/s, %.0f m)",
                    name, v.norm(), w.norm(), p.norm(), kMaxObjectSpeed, kMaxObjectSpin,
                    kMaxObjectDistance);
      return buf;
    }
  }
  const auto& joints = model.joints();
  for (std::size_t j = 0; j < joints.size(); ++j) {
    const int link = arm.joint_link[j];
    if (link < 0 || joints[j].type == model::JointType::kFixed) continue;
    const double q = arm.body->getJointPos(link);
    const double qd = arm.body->getJointVel(link);
    if (!std::isfinite(q) || !std::isfinite(qd)) {
      std::snprintf(buf, sizeof buf, "joint %s: position or rate is not finite",
                    joints[j].name.c_str());
      return buf;
    }
    if (std::abs(qd) > kMaxJointRateFactor * joints[j].velocity) {
      std::snprintf(buf, sizeof buf, "joint %s blew up: rate %.3g, %.0fx its rated %.3g",
                    joints[j].name.c_str(), qd, kMaxJointRateFactor, joints[j].velocity);
      return buf;
    }
  }
  return std::nullopt;
}

void TwinWorld::Impl::step() {
  for (const auto& servo : servos) {
    if (servo) servo->update();
  }
  for (Stop& stop : stops) {
    const double q = arm.body->getJointPos(stop.link);
    const bool near = q < stop.lower + stop.engage || q > stop.upper - stop.engage;
    if (near && !stop.in_world) world->addMultiBodyConstraint(stop.constraint.get());
    if (!near && stop.in_world) world->removeMultiBodyConstraint(stop.constraint.get());
    stop.in_world = near;
  }
  world->stepSimulation(scene.physics.step_s, 0, scene.physics.step_s);
  ++step_count;
  carry_anchored_contacts();
  // Deepest contact of every object, every step: a frame's last step could miss a transient.
  const int n = dispatcher->getNumManifolds();
  for (int k = 0; k < n; ++k) {
    const btPersistentManifold* m = dispatcher->getManifoldByIndexInternal(k);
    for (const btCollisionObject* body : {m->getBody0(), m->getBody1()}) {
      if (body->getUserIndex() != kTagObject) continue;
      SimObject& o = objects[static_cast<std::size_t>(body->getUserIndex2())];
      for (int c = 0; c < m->getNumContacts(); ++c) {
        o.peak_penetration_m = std::max(o.peak_penetration_m, -m->getContactPoint(c).getDistance());
      }
    }
  }
  if (auto problem = health_problem()) {
    faulted = true;
    state.health.ok = false;
    state.health.fault =
        *problem + " at t = " + format_time(static_cast<double>(step_count) * scene.physics.step_s);
    state.health.fault_time_s = static_cast<double>(step_count) * scene.physics.step_s;
  }
}

// A friction anchor keeps its contact point, normal included, for as long as the point's
// friction stays inside the cone (btPersistentManifold::replaceContactPoint). That suits an
// object resting on the table; for one held in the hand it leaves the normal where it was at
// the grasp while the hand turns: 45 degrees stale half-way through a base turn, until the
// point is replaced and the pad is found 0.8 mm inside the ball (seen here). So the normals
// and friction directions of anchored points between an object and the arm turn with the
// arm link, step by step. Points that slip are replaced by Bullet as before.
void TwinWorld::Impl::carry_anchored_contacts() {
  const auto basis_of = [&](int link) {
    const btMultiBodyLinkCollider* collider =
        link < 0 ? arm.body->getBaseCollider() : arm.body->getLinkCollider(link);
    return collider != nullptr ? collider->getWorldTransform().getBasis()
                               : btMatrix3x3::getIdentity();
  };
  const int n = dispatcher->getNumManifolds();
  for (int k = 0; k < n; ++k) {
    btPersistentManifold* m = dispatcher->getManifoldByIndexInternal(k);
    const btCollisionObject* a = m->getBody0();
    const btCollisionObject* b = m->getBody1();
    const bool a_is_arm = a->getUserIndex() == kTagArmLink && b->getUserIndex() == kTagObject;
    const bool b_is_arm = b->getUserIndex() == kTagArmLink && a->getUserIndex() == kTagObject;
    if (!a_is_arm && !b_is_arm) continue;
    const auto* collider = btMultiBodyLinkCollider::upcast(a_is_arm ? a : b);
    if (collider == nullptr) continue;
    const int link = collider->m_link;
    const btMatrix3x3 turn =
        basis_of(link) * previous_basis[static_cast<std::size_t>(link + 1)].transpose();
    for (int c = 0; c < m->getNumContacts(); ++c) {
      btManifoldPoint& point = m->getContactPoint(c);
      if (!(point.m_contactPointFlags & BT_CONTACT_FLAG_FRICTION_ANCHOR)) continue;
      point.m_normalWorldOnB = turn * point.m_normalWorldOnB;
      point.m_lateralFrictionDir1 = turn * point.m_lateralFrictionDir1;
      point.m_lateralFrictionDir2 = turn * point.m_lateralFrictionDir2;
    }
  }
  for (int link = -1; link < arm.body->getNumLinks(); ++link) {
    previous_basis[static_cast<std::size_t>(link + 1)] = basis_of(link);
  }
}

std::vector<Eigen::Isometry3d> TwinWorld::Impl::link_poses() const {
  const auto& links = model.links();
  std::vector<Eigen::Isometry3d> X_WL(links.size(), Eigen::Isometry3d::Identity());
  auto bullet_pose = [&](std::size_t l) {
    // The colliders' transforms are the ones updated after the step's integration (a link's
    // cached transform lags one step: 1 mm at the hand during a full-speed base turn).
    const int bl = arm.bullet_link[l];
    const btMultiBodyLinkCollider* collider =
        bl == -1 ? arm.body->getBaseCollider() : arm.body->getLinkCollider(bl);
    const btTransform X_WB = collider   ? collider->getWorldTransform()
                             : bl == -1 ? arm.body->getBaseWorldTransform()
                                        : arm.body->getLink(bl).m_cachedWorldTransform;
    return Eigen::Isometry3d(to_eigen(X_WB) * arm.X_LB[l].inverse());
  };
  X_WL[static_cast<std::size_t>(model.root_link())] =
      bullet_pose(static_cast<std::size_t>(model.root_link()));
  for (const model::Joint& j : model.joints()) {
    const auto c = static_cast<std::size_t>(j.child_link);
    X_WL[c] = arm.bullet_link[c] == ArmMultiBody::kNoBody
                  ? Eigen::Isometry3d(X_WL[static_cast<std::size_t>(j.parent_link)] * j.X_PJ)
                  : bullet_pose(c);
  }
  return X_WL;
}

void TwinWorld::Impl::read_state() {
  state.sim_time_s = static_cast<double>(step_count) * scene.physics.step_s;
  state.frame = step_count / steps_per_frame;
  if (faulted) return;  // keep the last sound values
  for (int i = 0; i < model::kJointCount; ++i) {
    state.measured[i] = arm.body->getJointPos(actuated_link[static_cast<std::size_t>(i)]);
    state.measured_velocity[i] = arm.body->getJointVel(actuated_link[static_cast<std::size_t>(i)]);
  }
  const int right_link = arm.joint_link[static_cast<std::size_t>(right_finger_joint)];
  state.gripper_opening_m = state.measured[model::kGripper] + arm.body->getJointPos(right_link);
  const std::vector<Eigen::Isometry3d> X_WL = link_poses();
  state.X_WG = X_WL[static_cast<std::size_t>(gripper_parent_link)] * X_HG;

  for (std::size_t i = 0; i < objects.size(); ++i) state.objects[i].contacts = ContactSummary{};
  state.contact_points = 0;
  const int n = dispatcher->getNumManifolds();
  for (int k = 0; k < n; ++k) {
    const btPersistentManifold* m = dispatcher->getManifoldByIndexInternal(k);
    const btCollisionObject* bodies[2] = {m->getBody0(), m->getBody1()};
    for (int c = 0; c < m->getNumContacts(); ++c) {
      const btManifoldPoint& pt = m->getContactPoint(c);
      if (pt.getDistance() > kTouchDistance) continue;
      ++state.contact_points;
      for (int side = 0; side < 2; ++side) {
        if (bodies[side]->getUserIndex() != kTagObject) continue;
        ContactSummary& s =
            state.objects[static_cast<std::size_t>(bodies[side]->getUserIndex2())].contacts;
        const btCollisionObject* other = bodies[1 - side];
        ++s.points;
        s.penetration_m = std::max(s.penetration_m, -pt.getDistance());
        switch (other->getUserIndex()) {
          case kTagTable:
            s.table = true;
            break;
          case kTagObject:
            s.other_object = true;
            break;
          case kTagArmLink: {
            const int link = other->getUserIndex2();
            if (link == finger_links[0] || link == finger_links[1]) {
              (link == finger_links[0] ? s.left_finger : s.right_finger) = true;
              s.finger_force_n += pt.getAppliedImpulse() / scene.physics.step_s;
            } else {
              s.other_arm_link = true;
            }
            break;
          }
          default:
            break;
        }
      }
    }
  }
  const bool opening =
      state.commanded[model::kGripper] > state.measured[model::kGripper] + kOpeningSlack;
  for (std::size_t i = 0; i < objects.size(); ++i) {
    ObjectState& os = state.objects[i];
    const btRigidBody& b = *objects[i].body;
    os.X_WO = to_eigen(b.getWorldTransform());
    os.v_WO = to_eigen(b.getLinearVelocity());
    os.peak_penetration_m = objects[i].peak_penetration_m;
    GraspMonitor::Input in;
    in.contacts = os.contacts;
    in.X_WO = os.X_WO;
    in.X_WG = state.X_WG;
    in.gripper_opening = opening;
    in.frame_s = scene.physics.servo_frame_s;
    os.grasp = objects[i].monitor.update(in);
    os.slip_m = objects[i].monitor.slip_m();
  }
}

TwinWorld::TwinWorld(const model::ArmModel& model, const Scene& scene)
    : TwinWorld(model, scene, model.home()) {}

TwinWorld::TwinWorld(const model::ArmModel& model, const Scene& scene,
                     const model::JointPositions& initial)
    : impl_(std::make_unique<Impl>(model, scene, initial)) {}

TwinWorld::~TwinWorld() = default;

Expected<double, CommandRefusal> TwinWorld::command(const model::JointPositions& q) {
  if (auto refusal = impl_->check(q)) return unexpected(*refusal);
  impl_->pending = q;
  impl_->has_pending = true;
  return impl_->state.sim_time_s;
}

Expected<double, CommandRefusal> TwinWorld::command_servo(const model::ServoDegrees& servo_deg) {
  for (int i = 0; i < model::kJointCount; ++i) {
    if (!std::isfinite(servo_deg[static_cast<std::size_t>(i)])) {
      return unexpected(
          CommandRefusal{CommandRefusal::Reason::kNonFinite,
                         std::string(channel_name(i)) + " is not a finite servo angle"});
    }
  }
  auto q = model::servo_to_joints(impl_->model, servo_deg);
  if (!q) return unexpected(CommandRefusal{CommandRefusal::Reason::kJointLimit, q.error()});
  return command(*q);
}

const TwinState& TwinWorld::advance_frame() {
  Impl& s = *impl_;
  if (s.has_pending && !s.faulted) s.latch(s.pending);
  s.has_pending = false;
  for (int k = 0; k < s.steps_per_frame; ++k) {
    if (s.faulted) {
      ++s.step_count;  // the clock goes on; the physics stays where it stopped
    } else {
      s.step();
    }
  }
  s.read_state();
  if (s.pacing == Pacing::kWallClock) {
    const double ahead = (s.state.sim_time_s - s.pace_sim_start) / s.pace_speed;
    std::this_thread::sleep_until(s.pace_wall_start +
                                  std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                      std::chrono::duration<double>(ahead)));
  }
  return s.state;
}

void TwinWorld::run_for(double seconds, const std::function<void(const TwinState&)>& on_frame) {
  const double end = impl_->state.sim_time_s + seconds - 1e-9;
  while (impl_->state.sim_time_s < end) {
    const TwinState& st = advance_frame();
    if (on_frame) on_frame(st);
  }
}

const TwinState& TwinWorld::state() const { return impl_->state; }
double TwinWorld::sim_time_s() const { return impl_->state.sim_time_s; }

void TwinWorld::set_pacing(Pacing pacing, double speed) {
  impl_->pacing = pacing;
  impl_->pace_speed = speed > 0.0 ? speed : 1.0;
  impl_->pace_wall_start = std::chrono::steady_clock::now();
  impl_->pace_sim_start = impl_->state.sim_time_s;
}

Expected<double, CommandRefusal> TwinWorld::apply_object_impulse(
    std::string_view object, const Eigen::Vector3d& impulse_Ns) {
  using R = CommandRefusal::Reason;
  if (!impulse_Ns.allFinite()) {
    return unexpected(CommandRefusal{R::kNonFinite, "the impulse must be finite"});
  }
  if (impl_->faulted) {
    return unexpected(
        CommandRefusal{R::kFaulted, "the twin has faulted: " + impl_->state.health.fault});
  }
  for (std::size_t i = 0; i < impl_->objects.size(); ++i) {
    if (impl_->scene.objects[i].name == object) {
      impl_->objects[i].body->applyCentralImpulse(to_bt(impulse_Ns));
      return impl_->state.sim_time_s;
    }
  }
  return unexpected(
      CommandRefusal{R::kUnknownObject, "no object named '" + std::string(object) + "'"});
}

void TwinWorld::Impl::set_friction(std::size_t object, double friction) {
  btRigidBody& body = *objects[object].body;
  body.setFriction(friction);
  // The points in place keep the friction combined when they were made: recombine them as
  // btManifoldResult::calculateCombinedFriction does (the product, within +-10).
  const int n = dispatcher->getNumManifolds();
  for (int k = 0; k < n; ++k) {
    btPersistentManifold* m = dispatcher->getManifoldByIndexInternal(k);
    if (m->getBody0() != &body && m->getBody1() != &body) continue;
    const btScalar combined = std::clamp(
        m->getBody0()->getFriction() * m->getBody1()->getFriction(), btScalar(-10), btScalar(10));
    for (int c = 0; c < m->getNumContacts(); ++c)
      m->getContactPoint(c).m_combinedFriction = combined;
  }
}

Expected<double, CommandRefusal> TwinWorld::stall_servo(int index) {
  using R = CommandRefusal::Reason;
  Impl& s = *impl_;
  if (index < 0 || index >= model::kJointCount) {
    return unexpected(CommandRefusal{R::kOutOfRange, "servo index " + std::to_string(index) +
                                                         " is not one: give 0..5 (M1..M6)"});
  }
  if (s.faulted)
    return unexpected(CommandRefusal{R::kFaulted, "the twin has faulted: " + s.state.health.fault});
  const auto& joints = s.model.joints();
  for (std::size_t j = 0; j < joints.size(); ++j) {
    const model::Joint& joint = joints[j];
    const bool drives = joint.actuated_index == index;
    const bool mirrors = joint.mimic_of >= 0 &&
                         joints[static_cast<std::size_t>(joint.mimic_of)].actuated_index == index;
    if (!s.servos[j] || !(drives || mirrors)) continue;
    s.stalled_joint[j] = true;
    s.servos[j]->stop_here();
  }
  s.stalled_servo[static_cast<std::size_t>(index)] = true;
  return s.state.sim_time_s;
}

Expected<double, CommandRefusal> TwinWorld::set_object_friction(std::string_view object,
                                                                double friction) {
  using R = CommandRefusal::Reason;
  Impl& s = *impl_;
  if (!slip_friction_ok(friction)) {
    return unexpected(CommandRefusal{R::kOutOfRange,
                                     "friction " + std::to_string(friction) + " is outside 0..1"});
  }
  for (std::size_t i = 0; i < s.objects.size(); ++i) {
    if (s.scene.objects[i].name == object) {
      s.set_friction(i, friction);
      return s.state.sim_time_s;
    }
  }
  return unexpected(
      CommandRefusal{R::kUnknownObject, "no object named '" + std::string(object) + "'"});
}

void TwinWorld::clear_faults() {
  Impl& s = *impl_;
  std::fill(s.stalled_joint.begin(), s.stalled_joint.end(), false);
  s.stalled_servo.fill(false);
  s.latch(s.state.commanded);  // each servo follows its present command again
  for (std::size_t i = 0; i < s.objects.size(); ++i) s.set_friction(i, s.scene.objects[i].friction);
}

bool TwinWorld::servo_stalled(int index) const {
  return index >= 0 && index < model::kJointCount &&
         impl_->stalled_servo[static_cast<std::size_t>(index)];
}

void TwinWorld::set_servo_power(double fraction) {
  const double clamped = std::isfinite(fraction) ? std::clamp(fraction, 0.0, 1.0) : 0.0;
  impl_->servo_power = clamped;
  for (const auto& servo : impl_->servos) {
    if (servo) servo->set_power(clamped);
  }
}

double TwinWorld::servo_power() const { return impl_->servo_power; }

const model::ArmModel& TwinWorld::model() const { return impl_->model; }
const Scene& TwinWorld::scene() const { return impl_->scene; }

}  // namespace braccio::sim
