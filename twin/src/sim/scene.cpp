#include "braccio/sim/scene.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "braccio/common/yaml_reader.hpp"
#include "braccio/model/units.hpp"

namespace braccio::sim {
namespace {

using Reader = YamlReader<SceneError>;

ObjectSpec read_object(const Reader& r, const YAML::Node& node, const std::string& path) {
  ObjectSpec o;
  o.name = r.text(node, "name", path);
  const std::string shape = r.text(node, "shape", path);
  if (shape == "sphere") {
    o.shape = ObjectSpec::Shape::kSphere;
    o.diameter_m = r.number_in(node, "diameter_m", path, 0.001, 0.5, "m");
  } else if (shape == "box") {
    o.shape = ObjectSpec::Shape::kBox;
    o.size_m = r.vector3_in(node, "size_m", path, 0.001, 0.5, "m");
  } else {
    r.fail(path + "shape", "expected 'sphere' or 'box', got '" + shape + "'");
  }
  o.mass_kg = r.number_in(node, "mass_kg", path, 0.0001, 10.0, "kg");
  const double yaw =
      model::deg_to_rad(r.number_in_or(node, "yaw_deg", path, -360.0, 360.0, "deg", 0.0));
  o.X_WO = Eigen::Translation3d(r.vector3_in(node, "position_m", path, -10.0, 10.0, "m")) *
           Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ());
  o.friction = r.number_in(node, "friction", path, 0.0, 2.0, "");
  o.rolling_friction = r.number_in_or(node, "rolling_friction", path, 0.0, 1.0, "", 0.0);
  o.spinning_friction = r.number_in_or(node, "spinning_friction", path, 0.0, 1.0, "", 0.0);
  o.friction_anchor = r.flag_or(node, "friction_anchor", path, false);
  // An object placed into the table would be thrown out of it on the first step.
  if (o.X_WO.translation().z() < o.half_height() - 1e-9) {
    r.fail(path + "position_m", "the object's centre is " +
                                    std::to_string(o.X_WO.translation().z() * 1e3) +
                                    " mm above the table, less than its half height");
  }
  return o;
}

}  // namespace

int PhysicsSettings::steps_per_frame() const {
  return static_cast<int>(std::lround(servo_frame_s / step_s));
}

double ObjectSpec::half_height() const {
  return shape == Shape::kSphere ? 0.5 * diameter_m : 0.5 * size_m.z();
}

const ObjectSpec& Scene::object(std::string_view name) const {
  for (const ObjectSpec& o : objects) {
    if (o.name == name) return o;
  }
  throw SceneError(source + ": no object named '" + std::string(name) + "'");
}

Scene parse_scene(std::string_view yaml, std::string_view source_name) {
  const Reader r{std::string(source_name)};
  const YAML::Node root = r.load(std::string(yaml));
  Scene scene;
  scene.source = std::string(source_name);

  const YAML::Node physics = r.child(root, "physics", "");
  PhysicsSettings& p = scene.physics;
  p.step_s = r.number_in(physics, "step_s", "physics.", 1e-5, 0.01, "s");
  const double iterations = r.positive(physics, "solver_iterations", "physics.");
  // Checked before the cast: past int's range the cast is undefined, and 0.5 would make 0.
  if (iterations != std::floor(iterations) || iterations > 10000.0) {
    r.fail("physics.solver_iterations",
           "expected a whole number 1..10000, got " + std::to_string(iterations));
  }
  p.solver_iterations = static_cast<int>(iterations);
  p.solver_residual_threshold =
      r.number_in_or(physics, "solver_residual_threshold", "physics.", 0.0, 1.0, "", 0.0);
  p.servo_frame_s = r.number_in(physics, "servo_frame_s", "physics.", 0.001, 0.1, "s");
  p.servo_time_constant_s =
      r.number_in(physics, "servo_time_constant_s", "physics.", 0.0001, 1.0, "s");
  p.gravity_m_s2 = r.vector3_in(physics, "gravity_m_s2", "physics.", -100.0, 100.0, "m/s^2");
  if (std::abs(p.steps_per_frame() * p.step_s - p.servo_frame_s) > 1e-12 ||
      p.steps_per_frame() < 1) {
    r.fail("physics.servo_frame_s", "expected a whole number of physics steps");
  }

  const YAML::Node table = r.child(root, "table", "");
  scene.table.size_m = r.vector3_in(table, "size_m", "table.", 0.01, 10.0, "m");
  scene.table.friction = r.number_in(table, "friction", "table.", 0.0, 2.0, "");
  scene.table.height_m =
      r.number_in_or(table, "height_m", "table.", 0.0, 10.0, "m", scene.table.height_m);
  if (!(scene.table.height_m > scene.table.size_m.z())) {
    r.fail("table.height_m", "expected more than the table top's thickness");
  }

  const YAML::Node arm = r.child(root, "arm", "");
  scene.arm.finger_friction = r.number_in(arm, "finger_friction", "arm.", 0.0, 2.0, "");
  scene.arm.link_friction = r.number_in(arm, "link_friction", "arm.", 0.0, 2.0, "");
  // The URDF's tighter bound (max_servo_offset_deg) is checked where the arm is built from it
  // (ArmModel::with_servo_offsets): a scene does not name its URDF.
  scene.arm.servo_offsets_deg =
      r.per_servo_in(arm, "servo_offsets_deg", "arm.", -90.0, 90.0, "deg");

  const YAML::Node objects = r.child(root, "objects", "");
  if (!objects.IsSequence()) r.fail("objects", "expected a list");
  for (std::size_t i = 0; i < objects.size(); ++i) {
    const std::string path = "objects[" + std::to_string(i) + "].";
    scene.objects.push_back(read_object(r, objects[i], path));
    for (std::size_t j = 0; j < i; ++j) {
      if (scene.objects[j].name == scene.objects[i].name) {
        r.fail(path + "name", "'" + scene.objects[i].name + "' is used twice");
      }
    }
  }
  return scene;
}

Scene load_scene(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw SceneError(path.string() + ": cannot open the scene file: " + std::strerror(errno));
  std::ostringstream text;
  text << in.rdbuf();
  return parse_scene(text.str(), path.string());
}

}  // namespace braccio::sim
