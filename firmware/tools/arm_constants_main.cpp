// braccio-fw-arm-constants URDF OUT.h: writes the C header of the arm's numbers the firmware
// needs (pins, servo ranges and calibration, speed limits, the floor guard's kinematic chain
// and shapes), read from the URDF through braccio::model, so the firmware restates none of
// them. The build runs it; the header lands in the build tree.

#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "braccio/model/arm_model.hpp"
#include "braccio/model/servo_calibration.hpp"

namespace {

using braccio::model::ArmModel;
using braccio::model::Joint;
using braccio::model::JointType;
using braccio::model::Shape;

std::string f(double value) {  // a float literal that round-trips a float
  char text[48];
  std::snprintf(text, sizeof text, "%.9gf", value);
  std::string s = text;
  if (s.find_first_of(".e") == std::string::npos) s.insert(s.size() - 1, ".0");
  return s;
}

template <typename Fn>
std::string list(int n, Fn item) {
  std::string s = "{";
  for (int i = 0; i < n; ++i) s += (i ? ", " : "") + item(i);
  return s + "}";
}

std::string matrix_row_major(const Eigen::Matrix3d& R) {
  return list(9, [&](int i) { return f(R(i / 3, i % 3)); });
}
std::string vec3(const Eigen::Vector3d& v) {
  return list(3, [&](int i) { return f(v[i]); });
}

// The servo range rounded inwards to whole centidegrees, so the firmware never allows a value
// the model refuses.
int low_cdeg(double deg) { return static_cast<int>(std::ceil(deg * 100.0 - 1e-6)); }
int high_cdeg(double deg) { return static_cast<int>(std::floor(deg * 100.0 + 1e-6)); }

std::string generate(const ArmModel& model, const std::string& urdf_name) {
  using braccio::model::kJointCount;
  std::ostringstream out;
  out << "/* Generated from " << urdf_name
      << " by braccio-fw-arm-constants (firmware/tools); do not edit. */\n"
      << "#ifndef BRACCIO_ARM_CONSTANTS_H\n#define BRACCIO_ARM_CONSTANTS_H\n\n"
      << "#define BRACCIO_SERVO_COUNT " << kJointCount << "\n\n";

  const auto servo = [&](int i) -> const braccio::model::ServoCalibration& {
    return *model.actuated_joint(i).servo;
  };
  out << "/* Arduino Mega pin of M1..M6 (<braccio:servo pin>) */\n"
      << "#define BRACCIO_SERVO_PINS "
      << list(kJointCount, [&](int i) { return std::to_string(servo(i).pin); }) << "\n";
  out << "/* Servo range in centidegrees: the joint limits seen through the calibration */\n"
      << "#define BRACCIO_SERVO_LOW_CDEG "
      << list(kJointCount,
              [&](int i) {
                return std::to_string(low_cdeg(braccio::model::servo_range(model, i).low_deg));
              })
      << "\n"
      << "#define BRACCIO_SERVO_HIGH_CDEG "
      << list(kJointCount,
              [&](int i) {
                return std::to_string(high_cdeg(braccio::model::servo_range(model, i).high_deg));
              })
      << "\n";
  out << "/* Every joint at 0 (the arm straight up, gripper closed): the pose at boot */\n"
      << "#define BRACCIO_SERVO_HOME_CDEG "
      << list(kJointCount,
              [&](int i) { return std::to_string(std::lround(servo(i).to_servo(0.0) * 100.0)); })
      << "\n";
  out << "/* Rated speed (<limit velocity>) and acceleration (<braccio:servo acceleration>) in "
         "servo degrees */\n"
      << "#define BRACCIO_SERVO_MAX_SPEED_DEG_S "
      << list(kJointCount,
              [&](int i) { return f(model.actuated_joint(i).velocity / servo(i).unit_per_degree); })
      << "\n"
      << "#define BRACCIO_SERVO_MAX_ACCEL_DEG_S2 "
      << list(kJointCount,
              [&](int i) { return f(servo(i).max_acceleration / servo(i).unit_per_degree); })
      << "\n";
  out << "/* Calibration: joint = sign * (servo_deg - zero_deg) * unit (rad or m per degree) */\n"
      << "#define BRACCIO_SERVO_ZERO_DEG "
      << list(kJointCount, [&](int i) { return f(servo(i).zero_deg); }) << "\n"
      << "#define BRACCIO_SERVO_SIGN " << list(kJointCount, [&](int i) { return f(servo(i).sign); })
      << "\n"
      << "#define BRACCIO_SERVO_UNIT_PER_DEG "
      << list(kJointCount, [&](int i) { return f(servo(i).unit_per_degree); }) << "\n"
      << "/* One arm's offsets over zero_deg (set_calibration) are within +-this */\n"
      << "#define BRACCIO_MAX_SERVO_OFFSET_CDEG "
      << std::lround(model.max_servo_offset_deg() * 100.0) << "\n\n";

  // The floor guard's chain: only the links it needs (a guarded shape, the gripper centre, or
  // a descendant of one), renumbered in the URDF's topological order.
  const auto& guard = model.floor_guard();
  const auto exempt = [&](int link) {
    for (int e : guard.exempt_links) {
      if (e == link) return true;
    }
    return false;
  };
  const int link_count = static_cast<int>(model.links().size());
  std::vector<bool> needed(static_cast<size_t>(link_count), false);
  for (int l = 0; l < link_count; ++l) {
    const bool guarded = !exempt(l) && !model.links()[static_cast<size_t>(l)].shapes.empty();
    if (!guarded && l != model.gripper_centre_link()) continue;
    for (int up = l; up >= 0;) {  // mark the link and its ancestors
      needed[static_cast<size_t>(up)] = true;
      const int pj = model.links()[static_cast<size_t>(up)].parent_joint;
      up = pj < 0 ? -1 : model.joints()[static_cast<size_t>(pj)].parent_link;
    }
  }
  std::vector<int> renumbered(static_cast<size_t>(link_count), -1);
  std::vector<int> order;  // old link indices in the new order
  renumbered[static_cast<size_t>(model.root_link())] = 0;
  order.push_back(model.root_link());
  std::vector<const Joint*> joints;
  for (const Joint& j : model.joints()) {
    if (!needed[static_cast<size_t>(j.child_link)]) continue;
    renumbered[static_cast<size_t>(j.child_link)] = static_cast<int>(order.size());
    order.push_back(j.child_link);
    joints.push_back(&j);
  }
  // A joint's value: multiplier * servo joint `source` + offset (mimic chains resolved).
  const auto source_of = [&](const Joint& j, double& multiplier, double& offset) {
    multiplier = 1.0;
    offset = 0.0;
    const Joint* at = &j;
    while (at->actuated_index < 0 && at->mimic_of >= 0) {
      offset = multiplier * at->mimic_offset + offset;
      multiplier *= at->mimic_multiplier;
      at = &model.joints()[static_cast<size_t>(at->mimic_of)];
    }
    return at->actuated_index;  // -1: fixed
  };

  out << "/* Floor guard chain. Links: ";
  for (size_t i = 0; i < order.size(); ++i) {
    out << (i ? ", " : "") << i << " " << model.links()[static_cast<size_t>(order[i])].name;
  }
  out << " */\n#define BRACCIO_FK_LINK_COUNT " << order.size() << "\n"
      << "#define BRACCIO_FK_JOINT_COUNT " << joints.size() << "\n"
      << "/* {type (0 fixed, 1 revolute, 2 prismatic), parent link, child link, source servo "
         "(-1 none), multiplier, offset, origin xyz, origin rotation (row-major), axis} */\n"
      << "#define BRACCIO_FK_JOINTS {";
  for (size_t i = 0; i < joints.size(); ++i) {
    const Joint& j = *joints[i];
    double multiplier = 1.0, offset = 0.0;
    const int servo_source = source_of(j, multiplier, offset);
    const int type = j.type == JointType::kFixed ? 0 : j.type == JointType::kRevolute ? 1 : 2;
    out << (i ? ", \\\n  " : " \\\n  ") << "{" << type << ", "
        << renumbered[static_cast<size_t>(j.parent_link)] << ", "
        << renumbered[static_cast<size_t>(j.child_link)] << ", " << servo_source << ", "
        << f(multiplier) << ", " << f(offset) << ", " << vec3(j.X_PJ.translation()) << ", "
        << matrix_row_major(j.X_PJ.linear()) << ", " << vec3(j.axis) << "}";
  }
  out << "}\n";

  out << "/* Guarded shapes: {link, kind (0 box, 1 cylinder, 2 sphere), origin xyz in the "
         "link, rotation (row-major), half extents (box) | radius, half length | radius} */\n";
  int shape_count = 0;
  std::string shapes;
  for (size_t n = 0; n < order.size(); ++n) {
    const int l = order[n];
    if (exempt(l)) continue;
    for (const Shape& s : model.links()[static_cast<size_t>(l)].shapes) {
      Eigen::Vector3d dims = Eigen::Vector3d::Zero();
      int kind = 0;
      switch (s.kind) {
        case Shape::Kind::kBox:
          dims = 0.5 * s.box_size;
          break;
        case Shape::Kind::kCylinder:
          kind = 1;
          dims = {s.radius, 0.5 * s.length, 0.0};
          break;
        case Shape::Kind::kSphere:
          kind = 2;
          dims = {s.radius, 0.0, 0.0};
          break;
      }
      shapes += (shape_count ? ", \\\n  " : " \\\n  ") + std::string("{") + std::to_string(n) +
                ", " + std::to_string(kind) + ", " + vec3(s.X_LS.translation()) + ", " +
                matrix_row_major(s.X_LS.linear()) + ", " + vec3(dims) + "}";
      ++shape_count;
    }
  }
  out << "#define BRACCIO_FK_SHAPE_COUNT " << shape_count << "\n"
      << "#define BRACCIO_FK_SHAPES {" << shapes << "}\n"
      << "#define BRACCIO_FK_GRIPPER_CENTRE_LINK "
      << renumbered[static_cast<size_t>(model.gripper_centre_link())] << "\n"
      << "/* <braccio:floor_guard>: every guarded shape and the gripper centre stay at or above "
         "table_z + margin (metres) */\n"
      << "#define BRACCIO_FLOOR_TABLE_Z_M " << f(guard.table_z) << "\n"
      << "#define BRACCIO_FLOOR_MARGIN_M " << f(guard.margin) << "\n\n"
      << "#endif\n";
  return out.str();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::cerr << "usage: braccio-fw-arm-constants URDF OUT.h\n";
    return 2;
  }
  try {
    const ArmModel model = ArmModel::load(argv[1]);
    const std::string text = generate(model, std::filesystem::path(argv[1]).filename().string());
    {  // leave an unchanged header alone so nothing rebuilds
      std::ifstream old(argv[2]);
      std::stringstream existing;
      existing << old.rdbuf();
      if (old && existing.str() == text) return 0;
    }
    std::ofstream file(argv[2]);
    file << text;
    if (!file) {
      std::cerr << "braccio-fw-arm-constants: cannot write " << argv[2] << "\n";
      return 1;
    }
  } catch (const std::exception& e) {
    std::cerr << "braccio-fw-arm-constants: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
