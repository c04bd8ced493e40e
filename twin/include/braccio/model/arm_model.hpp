#pragma once
// ArmModel: the Braccio as described by assets/braccio.urdf, built once and never changed.
//
// Everything here is read from the URDF (with urdfdom, plus the project's <braccio:...>
// extension elements read with TinyXML); no number of the arm is written in code. Units are
// SI: metres, radians, kilograms. Frames follow the URDF: z up, the table top at z = 0, all
// joints at 0 is the arm straight up.
//
// Loading throws ModelError naming the file, the element and what was expected.

#include <Eigen/Geometry>
#include <array>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace braccio::model {

class ModelError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The six actuated joints in servo order M1..M6: base, shoulder, elbow, wrist pitch and
/// wrist roll in radians, gripper (finger position) in metres.
inline constexpr int kJointCount = 6;
/// The five joints that move the gripper centre or its orientation (M1..M5).
inline constexpr int kArmJointCount = 5;
enum JointIndex : int {
  kBase = 0,
  kShoulder = 1,
  kElbow = 2,
  kWristPitch = 3,
  kWristRoll = 4,
  kGripper = 5
};

using JointPositions = Eigen::Matrix<double, kJointCount, 1>;
/// Servo degrees M1..M6, as Braccio.ServoMovement takes them.
using ServoDegrees = std::array<double, kJointCount>;

enum class JointType { kRevolute, kPrismatic, kFixed };

/// A collision primitive in its link's frame.
struct Shape {
  enum class Kind { kBox, kCylinder, kSphere };
  Kind kind = Kind::kBox;
  Eigen::Isometry3d X_LS = Eigen::Isometry3d::Identity();  // shape frame in link frame
  Eigen::Vector3d box_size = Eigen::Vector3d::Zero();      // full extents (box)
  double radius = 0.0;                                     // cylinder, sphere
  double length = 0.0;                                     // cylinder, along the shape's z
};

struct Inertial {
  double mass = 0.0;                                       // kg
  Eigen::Isometry3d X_LC = Eigen::Isometry3d::Identity();  // centre of mass frame in link frame
  Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero();       // about the COM, in X_LC's axes
};

/// joint = sign * (servo_deg - zero_deg) * unit_per_degree, zero_deg = urdf_zero_deg + this
/// arm's offset (ArmModel::with_servo_offsets).
struct ServoCalibration {
  std::string channel;  // "M1".."M6"
  int pin = -1;         // Arduino Mega pin of the shield's connector
  std::string servo_model;
  double zero_deg = 90.0;
  double urdf_zero_deg = 90.0;  // the URDF's, the same on every arm
  double sign = 1.0;
  double unit_per_degree = 0.0;   // rad per degree (revolute) or m per degree (gripper)
  double max_acceleration = 0.0;  // rad/s^2 or m/s^2: how fast the servo's speed can change

  double to_joint(double servo_deg) const {
    return sign * (servo_deg - zero_deg) * unit_per_degree;
  }
  double to_servo(double joint) const { return zero_deg + joint / (sign * unit_per_degree); }
};

struct Link {
  std::string name;
  int parent_joint = -1;  // -1 for the root
  std::optional<Inertial> inertial;
  std::vector<Shape> shapes;
};

struct Joint {
  std::string name;
  JointType type = JointType::kFixed;
  int parent_link = -1;
  int child_link = -1;
  Eigen::Isometry3d X_PJ = Eigen::Isometry3d::Identity();  // joint frame in parent link frame
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();         // unit, in the joint frame
  double lower = 0.0;                                      // limits (rad or m)
  double upper = 0.0;
  double effort = 0.0;    // stall torque (N m) or force (N)
  double velocity = 0.0;  // rated no-load speed (rad/s or m/s)
  int mimic_of = -1;      // index of the joint this one copies, or -1
  double mimic_multiplier = 1.0;
  double mimic_offset = 0.0;
  int actuated_index = -1;  // 0..5 (M1..M6) for the servo-driven joints, else -1
  std::optional<ServoCalibration> servo;
};

/// The lab report's workspace: the upper half of a sphere about the base's foot, minus a vertical
/// cylinder about the base axis.
struct Workspace {
  double radius = 0.0;
  double cylinder_radius = 0.0;
  double cylinder_height = 0.0;
};

struct FloorGuardSpec {
  double table_z = 0.0;
  double margin = 0.0;
  std::vector<int> exempt_links;  // link indices that rest on the table
};

/// A range of angles with its ends' cosines and sines (so the IK needs no trigonometry for
/// them on every call).
struct AngleRange {
  double lo = 0.0, hi = 0.0;
  double cos_lo = 1.0, sin_lo = 0.0, cos_hi = 1.0, sin_hi = 0.0;
};

/// The numbers the closed-form IK needs, derived from the URDF chain at load time (and
/// checked: the load fails if the chain does not have the shape the closed form assumes).
struct PlanarChain {
  double shoulder_height = 0.0;  // shoulder axis above the table
  double upper_arm = 0.0;        // shoulder axis to elbow axis
  double forearm = 0.0;          // elbow axis to wrist pitch axis
  double hand = 0.0;             // wrist pitch axis to the gripper centre
  // +1 if the URDF axis is +z (base) or +y (pitch joints), -1 if reversed.
  double base_axis_sign = 1.0;
  std::array<double, 3> pitch_axis_sign{1.0, 1.0, 1.0};  // shoulder, elbow, wrist pitch
  /// The joint limits as ranges of the lab report's DH angles: theta1 (base, about +z), theta2
  /// (upper arm from the horizontal), theta3 and theta4 (forearm and hand, each relative to the
  /// link before). theta1 = sb q1, theta2 = 90 deg - s2 q2, theta3 = -s3 q3, theta4 = -s4 q4.
  std::array<AngleRange, 4> dh_range{};
};

class ArmModel {
 public:
  static ArmModel load(const std::filesystem::path& urdf_path);
  static ArmModel parse(std::string_view urdf_xml, std::string_view source_name = "<string>");

  /// This model for one arm: each servo's zero moved by offsets_deg (M1..M6, degrees, rounded
  /// to the centidegree the firmware takes) from the URDF's zero_deg, where that arm's servo
  /// really is at the joint's zero (a horn seated a tooth off is 14.4 degrees). The servo
  /// ranges stay the servos' (0..180, 15..165, 10..73): the joint limits move with the zeros.
  /// Offsets are absolute (not added to this model's); past +-max_servo_offset_deg() or not
  /// finite throws ModelError naming the channel.
  ArmModel with_servo_offsets(const std::array<double, kJointCount>& offsets_deg) const;
  /// The offsets this model carries (all 0 for the URDF's own).
  const std::array<double, kJointCount>& servo_offsets_deg() const { return servo_offsets_deg_; }
  /// The URDF's <braccio:calibration max_servo_offset_deg>.
  double max_servo_offset_deg() const { return max_servo_offset_deg_; }

  const std::vector<Link>& links() const { return links_; }
  /// Joints in topological order: a joint's parent link is placed by an earlier joint.
  const std::vector<Joint>& joints() const { return joints_; }
  const Joint& actuated_joint(int index) const { return joints_[actuated_[index]]; }
  int actuated_joint_id(int index) const { return actuated_[index]; }

  int link_index(std::string_view name) const;  // throws ModelError if absent
  int joint_index(std::string_view name) const;
  int root_link() const { return root_link_; }
  int gripper_centre_link() const { return gripper_centre_link_; }
  std::array<int, 2> fingertip_links() const { return fingertip_links_; }

  const Workspace& workspace() const { return workspace_; }
  const FloorGuardSpec& floor_guard() const { return floor_guard_; }
  const PlanarChain& planar_chain() const { return planar_; }

  double total_mass() const;
  JointPositions lower_limits() const;
  JointPositions upper_limits() const;
  /// All joints at 0: the arm straight up (servo 90 on M1..M5), gripper closed; each within
  /// its limits (a calibrated gripper's 0 may lie past its servo's end).
  JointPositions home() const;

  const std::string& name() const { return name_; }
  const std::string& source() const { return source_; }

 private:
  ArmModel() = default;
  void derive_planar_chain();

  std::string name_;
  std::string source_;
  std::vector<Link> links_;
  std::vector<Joint> joints_;
  std::array<int, kJointCount> actuated_{};
  int root_link_ = -1;
  int gripper_centre_link_ = -1;
  std::array<int, 2> fingertip_links_{-1, -1};
  Workspace workspace_;
  FloorGuardSpec floor_guard_;
  PlanarChain planar_;
  std::array<double, kJointCount> servo_offsets_deg_{};
  double max_servo_offset_deg_ = 0.0;
};

}  // namespace braccio::model
