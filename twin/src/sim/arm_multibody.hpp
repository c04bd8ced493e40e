#pragma once
// The arm as a btMultiBody, built from the ArmModel (private to braccio_sim).
//
// Bullet places every link frame at the link's centre of mass, along its principal axes; the
// model's link frames are the URDF's (at the joint). X_LB below is the Bullet frame in the
// model's link frame. Links without mass that hang from a fixed joint (the gripper centre, the
// fingertip frames) are frames, not bodies, and get no Bullet link.

#include <BulletDynamics/Featherstone/btMultiBody.h>
#include <BulletDynamics/Featherstone/btMultiBodyDynamicsWorld.h>
#include <BulletDynamics/Featherstone/btMultiBodyLinkCollider.h>
#include <btBulletDynamicsCommon.h>

#include <memory>
#include <vector>

#include "braccio/model/arm_model.hpp"
#include "braccio/sim/scene.hpp"

namespace braccio::sim {

/// Tags stored in every collision object's user index, so a contact names its bodies.
inline constexpr int kTagTable = 1;
inline constexpr int kTagObject = 2;   // user index 2 = the object's index in the scene
inline constexpr int kTagArmLink = 3;  // user index 2 = the model link index

struct ArmMultiBody {
  std::unique_ptr<btMultiBody> body;
  std::vector<std::unique_ptr<btCollisionShape>> shapes;
  std::vector<std::unique_ptr<btMultiBodyLinkCollider>> colliders;
  /// Per model link: Bullet link index, -1 for the base, kNoBody for a pure frame.
  std::vector<int> bullet_link;
  /// Per model link: its Bullet frame in its model frame (identity for pure frames).
  std::vector<Eigen::Isometry3d> X_LB;
  /// Per model joint: the Bullet link it moves, or -1 (fixed joints).
  std::vector<int> joint_link;
  static constexpr int kNoBody = -2;
};

/// Builds the arm (fixed base at the world origin, every joint at q) and adds it, its colliders
/// and nothing else to `world`. Throws SimError if the model has a link Bullet cannot represent.
ArmMultiBody build_arm(const model::ArmModel& model, const ArmContactSpec& contact,
                       const model::JointPositions& q, btMultiBodyDynamicsWorld& world);

/// Bullet <-> Eigen, in double precision (the twin links Bullet's -float64 build).
inline btVector3 to_bt(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }
inline Eigen::Vector3d to_eigen(const btVector3& v) { return {v.x(), v.y(), v.z()}; }
btTransform to_bt(const Eigen::Isometry3d& X);
Eigen::Isometry3d to_eigen(const btTransform& X);

}  // namespace braccio::sim
