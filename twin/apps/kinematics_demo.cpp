// Prints the lab report's worked example (chapter 4.4.2) solved by this project's IK, both
// strategies, and what happens to a target out of reach.

#include <cmath>
#include <cstdio>
#include <exception>
#include <string>

#include "braccio/common/build_paths.hpp"
#include "braccio/model/arm_model.hpp"
#include "braccio/model/forward_kinematics.hpp"
#include "braccio/model/inverse_kinematics.hpp"
#include "braccio/model/lab_report_convention.hpp"
#include "braccio/model/servo_calibration.hpp"
#include "braccio/model/units.hpp"

using namespace braccio::model;

namespace {

void show(const ArmModel& model, const char* label, const Eigen::Vector3d& target_mm,
          IkStrategy strategy) {
  IkRequest request;
  request.p_WG = target_mm * 1e-3;
  request.strategy = strategy;
  request.check_floor = false;  // the lab report's targets are 10 mm above the table: show them all
  const IkResult result = solve_ik(model, request);
  std::printf("  %-6s (%6.1f, %6.1f, %5.1f) mm  %-10s ", label, target_mm.x(), target_mm.y(),
              target_mm.z(),
              strategy == IkStrategy::kLabReportSweep ? "lab_report_sweep" : "top_down");
  if (!result) {
    std::printf("refused (%s): %s\n", to_string(result.error().reason),
                result.error().message.c_str());
    return;
  }
  const LabReportDegrees logical = to_lab_report_degrees(model, result->q);
  const ServoDegrees servo = joints_to_servo(model, result->q);
  const Eigen::Vector3d reached = gripper_centre_pose(model, result->q).translation() * 1e3;
  LabReportDegrees truncated;
  for (size_t i = 0; i < 4; ++i) truncated[i] = std::trunc(logical[i]);
  const Eigen::Vector3d truncated_reach =
      gripper_centre_pose(model, from_lab_report_degrees(model, truncated)).translation() * 1e3;
  std::printf(
      "phi %7.2f deg  logical %7.3f %7.3f %7.3f %7.3f  servo M1..M4 %6.2f %6.2f %6.2f %6.2f"
      "  FK error %.1e mm  (truncated to whole degrees: misses by %.1f mm)\n",
      rad_to_deg(result->approach_angle), logical[0], logical[1], logical[2], logical[3], servo[0],
      servo[1], servo[2], servo[3], (reached - target_mm).norm(),
      (truncated_reach - target_mm).norm());
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const std::string urdf = argc > 1 ? argv[1] : braccio::build_paths::urdf();
    const ArmModel model = ArmModel::load(urdf);
    std::printf("Braccio model from %s: %zu links, %.0f g, reach %.0f mm\n", urdf.c_str(),
                model.links().size(), model.total_mass() * 1e3,
                (model.planar_chain().upper_arm + model.planar_chain().forearm +
                 model.planar_chain().hand) *
                    1e3);
    const Eigen::Vector3d home = gripper_centre_pose(model, model.home()).translation() * 1e3;
    std::printf("home (servo 90 everywhere): gripper centre at (%.1f, %.1f, %.1f) mm\n\n", home.x(),
                home.y(), home.z());
    std::printf(
        "The lab report's worked example (lab report's answers: pick 135 93 179 160, place 44 93 "
        "179 "
        "160, pick2 38 46 56 1):\n");
    const struct {
      const char* label;
      Eigen::Vector3d target;
    } targets[] = {{"pick", {-130, -130, 10}},
                   {"place", {-130, 130, 10}},
                   {"pick2", {160, -200, 10}},
                   {"far", {500, 0, 0}}};
    for (const auto& t : targets) {
      show(model, t.label, t.target, IkStrategy::kLabReportSweep);
      show(model, t.label, t.target, IkStrategy::kTopDown);
    }
    return 0;
  } catch (const std::exception& error) {
    std::fprintf(stderr, "braccio-kinematics-demo: %s\n", error.what());
    return 1;
  }
}
