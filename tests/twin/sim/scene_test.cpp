#include "braccio/sim/scene.hpp"
#include "braccio/common/build_paths.hpp"

#include <gtest/gtest.h>

#include <string>
#include <utility>
#include <vector>

namespace braccio::sim {
namespace {

TEST(Scene, DefaultSceneHasTheBallAndTheBoxUnderTheLabReportsPickPoints) {
  const Scene scene = load_scene(braccio::build_paths::scene());
  const ObjectSpec& ball = scene.object("ball");
  EXPECT_EQ(ball.shape, ObjectSpec::Shape::kSphere);
  EXPECT_DOUBLE_EQ(ball.diameter_m, 0.040);
  EXPECT_DOUBLE_EQ(ball.mass_kg, 0.030);
  EXPECT_NEAR(ball.X_WO.translation().x(), -0.130, 1e-12);
  EXPECT_NEAR(ball.X_WO.translation().y(), -0.130, 1e-12);
  EXPECT_NEAR(ball.X_WO.translation().z(), ball.half_height(), 1e-12);
  const ObjectSpec& box = scene.object("box");
  EXPECT_EQ(box.shape, ObjectSpec::Shape::kBox);
  EXPECT_TRUE(box.size_m.isApprox(Eigen::Vector3d::Constant(0.030)));
  EXPECT_DOUBLE_EQ(box.mass_kg, 0.030);
  EXPECT_NEAR(box.X_WO.translation().x(), 0.160, 1e-12);
  EXPECT_NEAR(box.X_WO.translation().y(), -0.200, 1e-12);
  EXPECT_EQ(scene.physics.steps_per_frame(), 20);
}

const char* const kMinimal = R"(
physics: {step_s: 0.001, solver_iterations: 50, servo_frame_s: 0.02, servo_time_constant_s: 0.01,
          gravity_m_s2: [0, 0, -9.81]}
table: {size_m: [0.8, 0.8, 0.04], friction: 0.8}
arm: {finger_friction: 1.0, link_friction: 0.5}
objects:
  - {name: ball, shape: sphere, diameter_m: 0.04, mass_kg: 0.03, position_m: [0, 0.2, 0.02],
     friction: 0.8}
)";

std::string error_of(const std::string& yaml) {
  try {
    parse_scene(yaml, "test.yaml");
  } catch (const SceneError& e) {
    return e.what();
  }
  return "";
}

TEST(Scene, ParsesAMinimalScene) {
  const Scene scene = parse_scene(kMinimal, "test.yaml");
  ASSERT_EQ(scene.objects.size(), 1u);
  EXPECT_DOUBLE_EQ(scene.table.height_m, 0.75);  // the optional key's default
  EXPECT_THROW(scene.object("box"), SceneError);
}

TEST(Scene, ErrorsNameTheFileAndTheKey) {
  std::string yaml = kMinimal;
  yaml.replace(yaml.find("mass_kg: 0.03"), 13, "mass_kg: -1");
  EXPECT_NE(error_of(yaml).find("test.yaml: objects[0].mass_kg: expected 0.0001..10 kg, got -1"),
            std::string::npos)
      << error_of(yaml);

  yaml = kMinimal;
  yaml.replace(yaml.find("servo_frame_s: 0.02"), 19, "servo_frame_s: 0.0205");
  EXPECT_NE(error_of(yaml).find("physics.servo_frame_s"), std::string::npos) << error_of(yaml);

  yaml = kMinimal;
  yaml.replace(yaml.find("shape: sphere"), 13, "shape: cone");
  EXPECT_NE(error_of(yaml).find("expected 'sphere' or 'box'"), std::string::npos);

  yaml = kMinimal;
  yaml.replace(yaml.find("[0, 0.2, 0.02]"), 14, "[0, 0.2, 0.01]");  // sunk into the table
  EXPECT_NE(error_of(yaml).find("less than its half height"), std::string::npos);

  EXPECT_NE(error_of("physics: [").find("test.yaml"), std::string::npos);
}

// Every number has both ends: past them Bullet would step for ever, or blow up at the first step.
TEST(Scene, EveryNumberIsBoundedAtBothEnds) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"diameter_m: 0.04", "diameter_m: 1e300"},
      {"mass_kg: 0.03", "mass_kg: 1e300"},
      {"     friction: 0.8}", "     friction: -0.5}"},
      {"position_m: [0, 0.2, 0.02]", "position_m: [1e300, 0.2, 0.02]"},
      {"step_s: 0.001", "step_s: 1e-300"},
      {"servo_time_constant_s: 0.01", "servo_time_constant_s: 1e300"},
      {"gravity_m_s2: [0, 0, -9.81]", "gravity_m_s2: [0, 0, -1e300]"},
      {"size_m: [0.8, 0.8, 0.04]", "size_m: [1e300, 0.8, 0.04]"},
      {"finger_friction: 1.0", "finger_friction: 1e300"},
  };
  for (const auto& [from, to] : cases) {
    std::string yaml = kMinimal;
    yaml.replace(yaml.find(from), from.size(), to);
    const std::string e = error_of(yaml);
    EXPECT_NE(e.find(".."), std::string::npos) << to << ": " << e;
    EXPECT_EQ(e.rfind("test.yaml: ", 0), 0u) << e;
  }
  std::string yaml = kMinimal;
  yaml.replace(yaml.find("     friction: 0.8}"), 19, "     friction: 0.8, yaw_deg: 1e308}");
  EXPECT_NE(error_of(yaml).find("yaw_deg: expected -360..360 deg"), std::string::npos)
      << error_of(yaml);
}

}  // namespace
}  // namespace braccio::sim
