#include "arm_multibody.hpp"

#include <Eigen/Eigenvalues>
#include <string>

#include "braccio/model/forward_kinematics.hpp"
#include "braccio/sim/sim_error.hpp"

#ifndef BT_USE_DOUBLE_PRECISION
#error "braccio_sim needs Bullet's double-precision build (single precision lets GJK sink spheres)"
#endif

namespace braccio::sim {

btTransform to_bt(const Eigen::Isometry3d& X) {
  const Eigen::Matrix3d R = X.rotation();
  const btMatrix3x3 basis(R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1),
                          R(2, 2));
  return btTransform(basis, to_bt(Eigen::Vector3d(X.translation())));
}

Eigen::Isometry3d to_eigen(const btTransform& X) {
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  const btMatrix3x3& B = X.getBasis();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out.linear()(r, c) = B[r][c];
  }
  out.translation() = to_eigen(X.getOrigin());
  return out;
}

namespace {

// Margin of the arm's convex shapes. Bullet's default (40 mm) is larger than a finger pad;
// boxes and cylinders keep their outer size and shrink their core by the margin.
constexpr double kShapeMargin = 0.001;
// Contact points farther apart than this are not handed to the solver. Bullet's default (no
// limit) solves every speculative point within its 20 mm breaking distance, a third of the
// step's cost near the table; 0 turns speculative contacts off and makes the hand jitter.
// 10 mm gives bit-identical grasps here.
constexpr double kContactProcessingThreshold = 0.010;

btQuaternion to_bt_quaternion(const Eigen::Matrix3d& R) {
  const Eigen::Quaterniond q(R);
  return btQuaternion(q.x(), q.y(), q.z(), q.w());
}

std::unique_ptr<btCollisionShape> make_primitive(const model::Shape& s) {
  std::unique_ptr<btConvexInternalShape> shape;
  switch (s.kind) {
    case model::Shape::Kind::kBox:
      shape = std::make_unique<btBoxShape>(to_bt(Eigen::Vector3d(0.5 * s.box_size)));
      break;
    case model::Shape::Kind::kCylinder:
      shape = std::make_unique<btCylinderShapeZ>(btVector3(s.radius, s.radius, 0.5 * s.length));
      break;
    case model::Shape::Kind::kSphere:
      return std::make_unique<btSphereShape>(s.radius);
  }
  shape->setMargin(kShapeMargin);
  return shape;
}

struct PrincipalFrame {
  Eigen::Isometry3d X_LB = Eigen::Isometry3d::Identity();
  Eigen::Vector3d inertia = Eigen::Vector3d::Zero();
  double mass = 0.0;
};

// Bullet wants the link frame at the COM and the inertia diagonal in it.
PrincipalFrame principal_frame(const model::Link& link) {
  PrincipalFrame f;
  const model::Inertial& in = *link.inertial;
  f.mass = in.mass;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(in.inertia);
  Eigen::Matrix3d V = eig.eigenvectors();
  if (V.determinant() < 0.0) V.col(2) = -V.col(2);
  // A diagonal inertia keeps the link's own axes (the solver may permute them otherwise).
  const Eigen::Matrix3d& I = in.inertia;
  if (I(0, 1) == 0.0 && I(0, 2) == 0.0 && I(1, 2) == 0.0) {
    V.setIdentity();
    f.inertia = I.diagonal();
  } else {
    f.inertia = eig.eigenvalues();
  }
  f.X_LB = in.X_LC;
  f.X_LB.linear() = in.X_LC.linear() * V;
  return f;
}

}  // namespace

ArmMultiBody build_arm(const model::ArmModel& model, const ArmContactSpec& contact,
                       const model::JointPositions& q, btMultiBodyDynamicsWorld& world) {
  const auto& links = model.links();
  const auto& joints = model.joints();
  ArmMultiBody arm;
  arm.bullet_link.assign(links.size(), ArmMultiBody::kNoBody);
  arm.X_LB.assign(links.size(), Eigen::Isometry3d::Identity());
  arm.joint_link.assign(joints.size(), -1);

  // Which links are bodies: every link with mass. A massless link must be a leaf frame on a
  // fixed joint with no shapes; anything else cannot be simulated.
  std::vector<PrincipalFrame> frames(links.size());
  int n_links = 0;
  for (std::size_t j = 0; j < joints.size(); ++j) {
    const model::Link& child = links[static_cast<std::size_t>(joints[j].child_link)];
    if (child.inertial && child.inertial->mass > 0.0) {
      ++n_links;
    } else if (joints[j].type != model::JointType::kFixed || !child.shapes.empty()) {
      throw SimError("link '" + child.name + "' has no mass but moves or collides");
    }
  }
  const int root = model.root_link();
  const model::Link& root_link = links[static_cast<std::size_t>(root)];
  if (!root_link.inertial) throw SimError("the root link '" + root_link.name + "' has no mass");
  frames[static_cast<std::size_t>(root)] = principal_frame(root_link);
  const PrincipalFrame& base = frames[static_cast<std::size_t>(root)];
  arm.body = std::make_unique<btMultiBody>(n_links, base.mass, to_bt(base.inertia),
                                           /*fixedBase=*/true, /*canSleep=*/false);
  arm.body->setBaseWorldTransform(to_bt(base.X_LB));  // the root link's frame is the world's
  arm.bullet_link[static_cast<std::size_t>(root)] = -1;
  arm.X_LB[static_cast<std::size_t>(root)] = base.X_LB;

  int next = 0;
  for (std::size_t j = 0; j < joints.size(); ++j) {
    const model::Joint& joint = joints[j];
    const auto c = static_cast<std::size_t>(joint.child_link);
    const auto p = static_cast<std::size_t>(joint.parent_link);
    if (!(links[c].inertial && links[c].inertial->mass > 0.0)) continue;  // a frame
    if (arm.bullet_link[p] == ArmMultiBody::kNoBody) {
      throw SimError("link '" + links[c].name + "' hangs from a massless frame");
    }
    frames[c] = principal_frame(links[c]);
    const PrincipalFrame& f = frames[c];
    const int i = next++;
    arm.bullet_link[c] = i;
    arm.X_LB[c] = f.X_LB;
    arm.joint_link[j] = i;

    // The joint frame (the child's link frame at q = 0) seen from both Bullet frames.
    const Eigen::Isometry3d X_BpJ = arm.X_LB[p].inverse() * joint.X_PJ;
    const Eigen::Isometry3d X_BcJ = f.X_LB.inverse();
    const btQuaternion parent_to_this =
        to_bt_quaternion(X_BcJ.linear() * X_BpJ.linear().transpose());
    const btVector3 axis = to_bt(Eigen::Vector3d(X_BcJ.linear() * joint.axis));
    const btVector3 parent_com_to_pivot = to_bt(Eigen::Vector3d(X_BpJ.translation()));
    const btVector3 pivot_to_com = to_bt(Eigen::Vector3d(-X_BcJ.translation()));
    const int parent = arm.bullet_link[p];
    switch (joint.type) {
      case model::JointType::kRevolute:
        arm.body->setupRevolute(i, f.mass, to_bt(f.inertia), parent, parent_to_this, axis,
                                parent_com_to_pivot, pivot_to_com, true);
        break;
      case model::JointType::kPrismatic:
        arm.body->setupPrismatic(i, f.mass, to_bt(f.inertia), parent, parent_to_this, axis,
                                 parent_com_to_pivot, pivot_to_com, true);
        break;
      case model::JointType::kFixed:
        arm.body->setupFixed(i, f.mass, to_bt(f.inertia), parent, parent_to_this,
                             parent_com_to_pivot, pivot_to_com);
        break;
    }
  }

  // Servos, not Bullet, damp the arm; self-collision is off (the fingers meet when closed).
  arm.body->setLinearDamping(0.0);
  arm.body->setAngularDamping(0.0);
  arm.body->setHasSelfCollision(false);
  arm.body->finalizeMultiDof();

  const std::vector<double> positions = model::all_joint_positions(model, q);
  for (std::size_t j = 0; j < joints.size(); ++j) {
    if (arm.joint_link[j] >= 0 && joints[j].type != model::JointType::kFixed) {
      arm.body->setJointPos(arm.joint_link[j], positions[j]);
    }
  }
  world.addMultiBody(arm.body.get());

  // Colliders, in the Bullet frames. A link with one shape at its COM uses it directly (the
  // specialised box-box and sphere-box algorithms then apply); others get a compound.
  btAlignedObjectArray<btQuaternion> scratch_q;
  btAlignedObjectArray<btVector3> scratch_v;
  arm.body->forwardKinematics(scratch_q, scratch_v);
  const std::vector<Eigen::Isometry3d> X_WL = model::forward_kinematics(model, q);
  std::vector<bool> is_finger(links.size(), false);
  for (std::size_t j = 0; j < joints.size(); ++j) {
    const bool gripper =
        joints[j].actuated_index == model::kGripper ||
        (joints[j].mimic_of >= 0 &&
         joints[static_cast<std::size_t>(joints[j].mimic_of)].actuated_index == model::kGripper);
    if (gripper) is_finger[static_cast<std::size_t>(joints[j].child_link)] = true;
  }
  for (std::size_t l = 0; l < links.size(); ++l) {
    if (arm.bullet_link[l] == ArmMultiBody::kNoBody || links[l].shapes.empty()) continue;
    std::unique_ptr<btCollisionShape> shape;
    const auto& shapes = links[l].shapes;
    const Eigen::Isometry3d X_BL = arm.X_LB[l].inverse();
    if (shapes.size() == 1 &&
        (X_BL * shapes[0].X_LS).isApprox(Eigen::Isometry3d::Identity(), 1e-12)) {
      shape = make_primitive(shapes[0]);
    } else {
      auto compound = std::make_unique<btCompoundShape>(/*enableDynamicAabbTree=*/false,
                                                        static_cast<int>(shapes.size()));
      for (const model::Shape& s : shapes) {
        arm.shapes.push_back(make_primitive(s));
        compound->addChildShape(to_bt(X_BL * s.X_LS), arm.shapes.back().get());
      }
      shape = std::move(compound);
    }
    const int bl = arm.bullet_link[l];
    auto collider = std::make_unique<btMultiBodyLinkCollider>(arm.body.get(), bl);
    collider->setCollisionShape(shape.get());
    collider->setWorldTransform(to_bt(X_WL[l] * arm.X_LB[l]));
    collider->setFriction(is_finger[l] ? contact.finger_friction : contact.link_friction);
    collider->setRestitution(0.0);
    collider->setContactProcessingThreshold(kContactProcessingThreshold);
    collider->setUserIndex(kTagArmLink);
    collider->setUserIndex2(static_cast<int>(l));
    if (bl == -1) {
      // The fixed base never moves: static, so it is never paired with the (static) table.
      collider->setCollisionFlags(collider->getCollisionFlags() |
                                  btCollisionObject::CF_STATIC_OBJECT);
      world.addCollisionObject(collider.get(), btBroadphaseProxy::StaticFilter,
                               btBroadphaseProxy::AllFilter ^ btBroadphaseProxy::StaticFilter);
      arm.body->setBaseCollider(collider.get());
    } else {
      world.addCollisionObject(collider.get(), btBroadphaseProxy::DefaultFilter,
                               btBroadphaseProxy::AllFilter);
      arm.body->getLink(bl).m_collider = collider.get();
    }
    arm.shapes.push_back(std::move(shape));
    arm.colliders.push_back(std::move(collider));
  }
  return arm;
}

}  // namespace braccio::sim
