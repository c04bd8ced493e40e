#include "braccio/sim/scene.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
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
    o.diameter_m = r.positive(node, "diameter_m", path);
  } else if (shape == "box") {
    o.shape = ObjectSpec::Shape::kBox;
    o.size_m = r.vector3(node, "size_m", path);
    if (!(o.size_m.minCoeff() > 0.0)) r.fail(path + "size_m", "expected positive extents");
  } else {
    r.fail(path + "shape", "expected 'sphere' or 'box', got '" + shape + "'");
  }
  o.mass_kg = r.positive(node, "mass_kg", path);
  const double yaw = model::deg_to_rad(r.number_or(node, "yaw_deg", path, 0.0));
  o.X_WO = Eigen::Translation3d(r.vector3(node, "position_m", path)) *
           Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ());
  o.friction = r.number(node, "friction", path);
  o.rolling_friction = r.number_or(node, "rolling_friction", path, 0.0);
  o.spinning_friction = r.number_or(node, "spinning_friction", path, 0.0);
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
  p.step_s = r.positive(physics, "step_s", "physics.");
  const double iterations = r.positive(physics, "solver_iterations", "physics.");
  // Checked before the cast: past int's range the cast is undefined, and 0.5 would make 0.
  if (iterations != std::floor(iterations) || iterations > 10000.0) {
    r.fail("physics.solver_iterations",
           "expected a whole number 1..10000, got " + std::to_string(iterations));
  }
  p.solver_iterations = static_cast<int>(iterations);
  p.solver_residual_threshold = r.number_or(physics, "solver_residual_threshold", "physics.", 0.0);
  if (p.solver_residual_threshold < 0.0) {
    r.fail("physics.solver_residual_threshold", "expected 0 or more");
  }
  p.servo_frame_s = r.positive(physics, "servo_frame_s", "physics.");
  p.servo_time_constant_s = r.positive(physics, "servo_time_constant_s", "physics.");
  p.gravity_m_s2 = r.vector3(physics, "gravity_m_s2", "physics.");
  if (std::abs(p.steps_per_frame() * p.step_s - p.servo_frame_s) > 1e-12 ||
      p.steps_per_frame() < 1) {
    r.fail("physics.servo_frame_s", "expected a whole number of physics steps");
  }

  const YAML::Node table = r.child(root, "table", "");
  scene.table.size_m = r.vector3(table, "size_m", "table.");
  scene.table.friction = r.number(table, "friction", "table.");
  scene.table.height_m = r.number_or(table, "height_m", "table.", scene.table.height_m);
  if (!(scene.table.height_m > scene.table.size_m.z())) {
    r.fail("table.height_m", "expected more than the table top's thickness");
  }

  const YAML::Node arm = r.child(root, "arm", "");
  scene.arm.finger_friction = r.number(arm, "finger_friction", "arm.");
  scene.arm.link_friction = r.number(arm, "link_friction", "arm.");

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
  if (!in) throw SceneError(path.string() + ": cannot open the scene file");
  std::ostringstream text;
  text << in.rdbuf();
  return parse_scene(text.str(), path.string());
}

}  // namespace braccio::sim
