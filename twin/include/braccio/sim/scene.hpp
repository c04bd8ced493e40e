#pragma once
// Scene: what the twin's world holds besides the arm (the table and the objects to pick) and
// the physics settings, read from a scene file (assets/scenes/*.yaml).
//
// Units are SI (m, kg, s); the file names them in its keys and gives yaw in degrees. World frame
// as in the URDF: z up, the table top at z = 0. Loading throws SceneError naming the file, the
// key and what was expected; nothing in a scene has a default except where noted.

#include <Eigen/Geometry>
#include <array>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace braccio::sim {

class SceneError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct PhysicsSettings {
  double step_s = 0.001;  // fixed physics step
  int solver_iterations = 50;
  /// The solver stops iterating early once the sum of squared impulse changes of an iteration
  /// falls below this (N^2 s^2); 0 runs every iteration. Optional key.
  double solver_residual_threshold = 0.0;
  double servo_frame_s = 0.020;          // commands are latched and state reported at this period
  double servo_time_constant_s = 0.010;  // servo position loop: speed = error / tau, capped
  Eigen::Vector3d gravity_m_s2{0.0, 0.0, -9.81};

  /// Physics steps per servo frame; the load checks that the frame is a whole number of steps.
  int steps_per_frame() const;
};

struct TableSpec {
  Eigen::Vector3d size_m{0.8, 0.8, 0.04};  // full extents; the top face is at z = 0
  double height_m = 0.75;  // the floor is this far below the top (optional key; a dropped
                           // object lands there instead of falling for ever)
  double friction = 0.8;
};

struct ArmContactSpec {
  double finger_friction = 1.0;
  double link_friction = 0.5;
  /// The twin's arm as built (optional key, M1..M6, degrees): where its servos really sit
  /// over the URDF's zero_deg, the error a calibration (the gateway's arm.calibration) must
  /// find. Unknown to the planner; all 0 is the URDF's arm.
  std::array<double, 6> servo_offsets_deg{};
};

struct ObjectSpec {
  enum class Shape { kSphere, kBox };
  std::string name;
  Shape shape = Shape::kSphere;
  double diameter_m = 0.0;                           // sphere
  Eigen::Vector3d size_m = Eigen::Vector3d::Zero();  // box, full extents
  double mass_kg = 0.0;
  Eigen::Isometry3d X_WO = Eigen::Isometry3d::Identity();  // initial pose (centre)
  double friction = 0.8;
  double rolling_friction = 0.0;
  double spinning_friction = 0.0;
  bool friction_anchor = false;

  /// Half the object's height: its centre's z when it rests upright on the table.
  double half_height() const;
};

struct Scene {
  std::string source;  // file name, for messages
  PhysicsSettings physics;
  TableSpec table;
  ArmContactSpec arm;
  std::vector<ObjectSpec> objects;

  /// The object named `name`; throws SceneError if there is none.
  const ObjectSpec& object(std::string_view name) const;
};

Scene load_scene(const std::filesystem::path& path);
Scene parse_scene(std::string_view yaml, std::string_view source_name = "<string>");

}  // namespace braccio::sim
