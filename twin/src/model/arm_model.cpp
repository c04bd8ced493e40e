#include "braccio/model/arm_model.hpp"

#include <console_bridge/console.h>
#include <tinyxml.h>
#include <urdf_parser/urdf_parser.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>

#include "braccio/model/units.hpp"

namespace braccio::model {
namespace {

// urdfdom reports parse errors through console_bridge; collect them for the exception text
// instead of letting them go to stderr.
class CapturingLog : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char* /*file*/,
           int /*line*/) override {
    if (level >= console_bridge::CONSOLE_BRIDGE_LOG_WARN) {
      if (!text_.empty()) text_ += "; ";
      text_ += text;
    }
  }
  const std::string& text() const { return text_; }

 private:
  std::string text_;
};

Eigen::Isometry3d to_isometry(const urdf::Pose& pose) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() = Eigen::Vector3d(pose.position.x, pose.position.y, pose.position.z);
  X.linear() =
      Eigen::Quaterniond(pose.rotation.w, pose.rotation.x, pose.rotation.y, pose.rotation.z)
          .normalized()
          .toRotationMatrix();
  return X;
}

[[noreturn]] void fail(std::string_view source, const std::string& what) {
  throw ModelError(std::string(source) + ": " + what);
}

double attribute_double(const TiXmlElement& element, const char* name, std::string_view source,
                        std::optional<double> fallback = std::nullopt) {
  const char* text = element.Attribute(name);
  if (text == nullptr) {
    if (fallback) return *fallback;
    fail(source, "<" + std::string(element.Value()) + "> needs the attribute " + name);
  }
  char* end = nullptr;
  const double value = std::strtod(text, &end);
  if (end == text || *end != '\0' || !std::isfinite(value)) {
    fail(source, "<" + std::string(element.Value()) + "> attribute " + name + "=\"" + text +
                     "\" is not a finite number");
  }
  return value;
}

bool is_identity_rotation(const Eigen::Isometry3d& X) {
  return (X.linear() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-12;
}

bool is_along_z(const Eigen::Vector3d& v) {
  return std::abs(v.x()) < 1e-12 && std::abs(v.y()) < 1e-12;
}

// +1 or -1 if axis is +reference or -reference, 0 otherwise.
double axis_sign(const Eigen::Vector3d& axis, const Eigen::Vector3d& reference) {
  const double dot = axis.dot(reference);
  if (std::abs(std::abs(dot) - 1.0) > 1e-12) return 0.0;
  return dot > 0 ? 1.0 : -1.0;
}

}  // namespace

ArmModel ArmModel::load(const std::filesystem::path& urdf_path) {
  std::ifstream in(urdf_path);
  if (!in) {
    throw ModelError("cannot open the arm description " + urdf_path.string() + ": " +
                     std::strerror(errno));
  }
  std::stringstream text;
  text << in.rdbuf();
  return parse(text.str(), urdf_path.string());
}

ArmModel ArmModel::parse(std::string_view urdf_xml, std::string_view source_name) {
  const std::string xml(urdf_xml);
  ArmModel model;
  model.source_ = std::string(source_name);
  const std::string_view source = model.source_;

  CapturingLog log;
  console_bridge::useOutputHandler(&log);
  const urdf::ModelInterfaceSharedPtr urdf = urdf::parseURDF(xml);
  console_bridge::restorePreviousOutputHandler();
  if (!urdf) fail(source, "not a valid URDF: " + log.text());

  TiXmlDocument document;
  document.Parse(xml.c_str());
  const TiXmlElement* robot = document.RootElement();
  if (document.Error() || robot == nullptr) fail(source, "not valid XML");
  model.name_ = urdf->getName();

  // Links and joints in document order, so indices are stable and readable.
  std::map<std::string, int, std::less<>> link_ids;
  for (const TiXmlElement* e = robot->FirstChildElement("link"); e != nullptr;
       e = e->NextSiblingElement("link")) {
    const std::string link_name = e->Attribute("name");
    const urdf::LinkConstSharedPtr src = urdf->getLink(link_name);
    Link link;
    link.name = link_name;
    if (src->inertial) {
      Inertial inertial;
      inertial.mass = src->inertial->mass;
      inertial.X_LC = to_isometry(src->inertial->origin);
      const auto& i = *src->inertial;
      inertial.inertia << i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz;
      link.inertial = inertial;
    }
    for (const urdf::CollisionSharedPtr& collision : src->collision_array) {
      Shape shape;
      shape.X_LS = to_isometry(collision->origin);
      switch (collision->geometry->type) {
        case urdf::Geometry::BOX: {
          const auto& box = dynamic_cast<const urdf::Box&>(*collision->geometry);
          shape.kind = Shape::Kind::kBox;
          shape.box_size = Eigen::Vector3d(box.dim.x, box.dim.y, box.dim.z);
          break;
        }
        case urdf::Geometry::CYLINDER: {
          const auto& cylinder = dynamic_cast<const urdf::Cylinder&>(*collision->geometry);
          shape.kind = Shape::Kind::kCylinder;
          shape.radius = cylinder.radius;
          shape.length = cylinder.length;
          break;
        }
        case urdf::Geometry::SPHERE: {
          shape.kind = Shape::Kind::kSphere;
          shape.radius = dynamic_cast<const urdf::Sphere&>(*collision->geometry).radius;
          break;
        }
        default:
          fail(source, "link " + link_name +
                           ": collision shapes must be primitives (box, cylinder, sphere); "
                           "meshes are not supported");
      }
      link.shapes.push_back(shape);
    }
    link_ids.emplace(link_name, static_cast<int>(model.links_.size()));
    model.links_.push_back(std::move(link));
  }
  model.root_link_ = link_ids.at(urdf->getRoot()->name);

  std::vector<Joint> unordered;
  std::map<std::string, const TiXmlElement*, std::less<>> servo_elements;
  for (const TiXmlElement* e = robot->FirstChildElement("joint"); e != nullptr;
       e = e->NextSiblingElement("joint")) {
    const std::string joint_name = e->Attribute("name");
    const urdf::JointConstSharedPtr src = urdf->getJoint(joint_name);
    Joint joint;
    joint.name = joint_name;
    switch (src->type) {
      case urdf::Joint::REVOLUTE:
        joint.type = JointType::kRevolute;
        break;
      case urdf::Joint::PRISMATIC:
        joint.type = JointType::kPrismatic;
        break;
      case urdf::Joint::FIXED:
        joint.type = JointType::kFixed;
        break;
      default:
        fail(source, "joint " + joint_name +
                         ": only revolute, prismatic and fixed joints are "
                         "supported (the Braccio has no other kind)");
    }
    joint.parent_link = link_ids.at(src->parent_link_name);
    joint.child_link = link_ids.at(src->child_link_name);
    joint.X_PJ = to_isometry(src->parent_to_joint_origin_transform);
    if (joint.type != JointType::kFixed) {
      joint.axis = Eigen::Vector3d(src->axis.x, src->axis.y, src->axis.z).normalized();
      if (!src->limits) fail(source, "joint " + joint_name + " needs a <limit>");
      joint.lower = src->limits->lower;
      joint.upper = src->limits->upper;
      joint.effort = src->limits->effort;
      joint.velocity = src->limits->velocity;
      if (!(joint.lower < joint.upper) || joint.effort <= 0 || joint.velocity <= 0) {
        fail(source, "joint " + joint_name +
                         ": <limit> needs lower < upper and positive effort and velocity");
      }
    }
    if (src->mimic) {
      joint.mimic_multiplier = src->mimic->multiplier;
      joint.mimic_offset = src->mimic->offset;
    }
    if (const TiXmlElement* servo = e->FirstChildElement("braccio:servo")) {
      servo_elements.emplace(joint_name, servo);
    }
    unordered.push_back(std::move(joint));
  }

  // Topological order: parents before children.
  std::vector<bool> placed(model.links_.size(), false);
  placed[static_cast<size_t>(model.root_link_)] = true;
  while (!unordered.empty()) {
    const auto ready = std::find_if(unordered.begin(), unordered.end(), [&](const Joint& j) {
      return placed[static_cast<size_t>(j.parent_link)];
    });
    if (ready == unordered.end()) fail(source, "the joints do not form a tree from the root");
    placed[static_cast<size_t>(ready->child_link)] = true;
    model.links_[static_cast<size_t>(ready->child_link)].parent_joint =
        static_cast<int>(model.joints_.size());
    model.joints_.push_back(std::move(*ready));
    unordered.erase(ready);
  }

  for (Joint& joint : model.joints_) {
    const urdf::JointConstSharedPtr src = urdf->getJoint(joint.name);
    if (src->mimic) joint.mimic_of = model.joint_index(src->mimic->joint_name);
  }

  // Servo calibration.
  std::array<bool, kJointCount> seen{};
  for (int id = 0; id < static_cast<int>(model.joints_.size()); ++id) {
    Joint& joint = model.joints_[static_cast<size_t>(id)];
    const auto found = servo_elements.find(joint.name);
    if (found == servo_elements.end()) continue;
    const TiXmlElement& e = *found->second;
    ServoCalibration servo;
    const char* channel = e.Attribute("channel");
    servo.channel = channel != nullptr ? channel : "";
    if (servo.channel.size() != 2 || servo.channel[0] != 'M' || servo.channel[1] < '1' ||
        servo.channel[1] > '6') {
      fail(source, "joint " + joint.name + ": <braccio:servo channel> must be M1..M6, got \"" +
                       servo.channel + "\"");
    }
    const int index = servo.channel[1] - '1';
    if (seen[static_cast<size_t>(index)])
      fail(source, "servo channel " + servo.channel + " used twice");
    seen[static_cast<size_t>(index)] = true;
    servo.pin = static_cast<int>(attribute_double(e, "pin", source));
    const char* servo_model = e.Attribute("model");
    servo.servo_model = servo_model != nullptr ? servo_model : "";
    servo.zero_deg = servo.urdf_zero_deg = attribute_double(e, "zero_deg", source);
    servo.sign = attribute_double(e, "sign", source);
    if (servo.sign != 1.0 && servo.sign != -1.0) {
      fail(source, "joint " + joint.name + ": <braccio:servo sign> must be 1 or -1");
    }
    if (joint.type == JointType::kRevolute) {
      servo.unit_per_degree = deg_to_rad(1.0);
    } else if (joint.type == JointType::kPrismatic) {
      servo.unit_per_degree = attribute_double(e, "metres_per_degree", source);
      if (servo.unit_per_degree <= 0) fail(source, "metres_per_degree must be positive");
    } else {
      fail(source, "joint " + joint.name + " is fixed and cannot have a servo");
    }
    servo.max_acceleration = attribute_double(e, "acceleration", source);
    if (servo.max_acceleration <= 0)
      fail(source, "joint " + joint.name + ": acceleration must be positive");
    joint.servo = servo;
    joint.actuated_index = index;
    model.actuated_[static_cast<size_t>(index)] = id;
  }
  for (int i = 0; i < kJointCount; ++i) {
    if (!seen[static_cast<size_t>(i)]) {
      fail(source, "no joint has <braccio:servo channel=\"M" + std::to_string(i + 1) + "\">");
    }
  }
  if (model.actuated_joint(kGripper).type != JointType::kPrismatic) {
    fail(source, "the gripper (M6) must be a prismatic finger joint");
  }

  // Workspace and floor guard.
  const TiXmlElement* workspace = robot->FirstChildElement("braccio:workspace");
  if (workspace == nullptr) fail(source, "missing <braccio:workspace>");
  model.workspace_.radius = attribute_double(*workspace, "radius", source);
  model.workspace_.cylinder_radius = attribute_double(*workspace, "cylinder_radius", source);
  model.workspace_.cylinder_height = attribute_double(*workspace, "cylinder_height", source);

  const TiXmlElement* floor = robot->FirstChildElement("braccio:floor_guard");
  if (floor == nullptr) fail(source, "missing <braccio:floor_guard>");
  model.floor_guard_.table_z = attribute_double(*floor, "table_z", source);
  model.floor_guard_.margin = attribute_double(*floor, "margin", source);
  if (const char* exempt = floor->Attribute("exempt_links")) {
    std::istringstream names(exempt);
    for (std::string link_name; names >> link_name;) {
      model.floor_guard_.exempt_links.push_back(model.link_index(link_name));
    }
  }

  const TiXmlElement* calibration = robot->FirstChildElement("braccio:calibration");
  if (calibration == nullptr) fail(source, "missing <braccio:calibration>");
  model.max_servo_offset_deg_ = attribute_double(*calibration, "max_servo_offset_deg", source);
  if (!(model.max_servo_offset_deg_ > 0.0 && model.max_servo_offset_deg_ < 90.0)) {
    fail(source, "<braccio:calibration max_servo_offset_deg> must be in 0..90 degrees");
  }

  model.gripper_centre_link_ = model.link_index("gripper_centre");
  model.fingertip_links_ = {model.link_index("finger_left_tip"),
                            model.link_index("finger_right_tip")};
  model.derive_planar_chain();
  return model;
}

void ArmModel::derive_planar_chain() {
  const auto require = [&](bool ok, const std::string& what) {
    if (!ok) {
      fail(source_, "the closed-form IK needs " + what + "; this URDF does not have that shape");
    }
  };
  const Joint& base = actuated_joint(kBase);
  require(base.parent_link == root_link_ && is_identity_rotation(base.X_PJ) &&
              is_along_z(base.X_PJ.translation()),
          "the base joint on the root link, above its origin");
  planar_.base_axis_sign = axis_sign(base.axis, Eigen::Vector3d::UnitZ());
  require(planar_.base_axis_sign != 0.0, "the base axis along z");

  // Sum of origin offsets along z between two joints' frames, through fixed joints only.
  const auto z_offset_between = [&](int from_joint, int to_joint) {
    double z = 0.0;
    for (int id = to_joint; id != from_joint;) {
      const Joint& joint = joints_[static_cast<size_t>(id)];
      require(is_identity_rotation(joint.X_PJ) && is_along_z(joint.X_PJ.translation()),
              "joint origins along the link's z axis with no rotation (joint " + joint.name + ")");
      z += joint.X_PJ.translation().z();
      const int parent_joint = links_[static_cast<size_t>(joint.parent_link)].parent_joint;
      require(parent_joint >= 0, "a serial chain base -> shoulder -> elbow -> wrist");
      id = parent_joint;
      require(id == from_joint || joints_[static_cast<size_t>(id)].type == JointType::kFixed ||
                  joints_[static_cast<size_t>(id)].actuated_index == kWristRoll,
              "a serial chain base -> shoulder -> elbow -> wrist pitch -> gripper centre");
    }
    return z;
  };

  planar_.shoulder_height =
      base.X_PJ.translation().z() + z_offset_between(actuated_[kBase], actuated_[kShoulder]);
  planar_.upper_arm = z_offset_between(actuated_[kShoulder], actuated_[kElbow]);
  planar_.forearm = z_offset_between(actuated_[kElbow], actuated_[kWristPitch]);
  const int centre_joint = links_[static_cast<size_t>(gripper_centre_link_)].parent_joint;
  planar_.hand = z_offset_between(actuated_[kWristPitch], centre_joint);

  for (int k = 0; k < 3; ++k) {
    const Joint& joint = actuated_joint(kShoulder + k);
    planar_.pitch_axis_sign[static_cast<size_t>(k)] =
        axis_sign(joint.axis, Eigen::Vector3d::UnitY());
    require(joint.type == JointType::kRevolute &&
                planar_.pitch_axis_sign[static_cast<size_t>(k)] != 0.0,
            "shoulder, elbow and wrist pitch turning about y");
  }
  const Joint& roll = actuated_joint(kWristRoll);
  require(
      roll.type == JointType::kRevolute && axis_sign(roll.axis, Eigen::Vector3d::UnitZ()) != 0.0,
      "the wrist roll turning about the hand's axis (z)");
  require(planar_.upper_arm > 0 && planar_.forearm > 0 && planar_.hand > 0,
          "positive link lengths");

  const auto range = [](double a, double b) {
    AngleRange r;
    r.lo = std::min(a, b);
    r.hi = std::max(a, b);
    r.cos_lo = std::cos(r.lo);
    r.sin_lo = std::sin(r.lo);
    r.cos_hi = std::cos(r.hi);
    r.sin_hi = std::sin(r.hi);
    return r;
  };
  const double sb = planar_.base_axis_sign;
  const auto& s = planar_.pitch_axis_sign;
  planar_.dh_range[0] = range(sb * base.lower, sb * base.upper);
  const Joint& shoulder = actuated_joint(kShoulder);
  planar_.dh_range[1] = range(kPi / 2 - s[0] * shoulder.lower, kPi / 2 - s[0] * shoulder.upper);
  const Joint& elbow = actuated_joint(kElbow);
  planar_.dh_range[2] = range(-s[1] * elbow.lower, -s[1] * elbow.upper);
  const Joint& pitch = actuated_joint(kWristPitch);
  planar_.dh_range[3] = range(-s[2] * pitch.lower, -s[2] * pitch.upper);
}

ArmModel ArmModel::with_servo_offsets(const std::array<double, kJointCount>& offsets_deg) const {
  ArmModel arm = *this;
  for (int i = 0; i < kJointCount; ++i) {
    const double offset = std::round(offsets_deg[static_cast<size_t>(i)] * 100.0) / 100.0;
    const std::string channel = "M" + std::to_string(i + 1);
    if (!std::isfinite(offset) || std::abs(offset) > max_servo_offset_deg_) {
      char text[160];
      std::snprintf(text, sizeof text,
                    "%s's servo offset %g deg is outside -%g..%g deg (past that, seat the "
                    "servo's horn a tooth closer to its zero)",
                    channel.c_str(), offsets_deg[static_cast<size_t>(i)], max_servo_offset_deg_,
                    max_servo_offset_deg_);
      throw ModelError(text);
    }
    Joint& joint = arm.joints_[static_cast<size_t>(actuated_[static_cast<size_t>(i)])];
    ServoCalibration& servo = *joint.servo;
    const double servo_a = servo.to_servo(joint.lower), servo_b = servo.to_servo(joint.upper);
    servo.zero_deg = servo.urdf_zero_deg + offset;
    const double a = servo.to_joint(servo_a), b = servo.to_joint(servo_b);
    joint.lower = std::min(a, b);
    joint.upper = std::max(a, b);
    arm.servo_offsets_deg_[static_cast<size_t>(i)] = offset;
  }
  arm.derive_planar_chain();
  return arm;
}

JointPositions ArmModel::home() const {
  return JointPositions::Zero().cwiseMax(lower_limits()).cwiseMin(upper_limits());
}

int ArmModel::link_index(std::string_view name) const {
  for (size_t i = 0; i < links_.size(); ++i) {
    if (links_[i].name == name) return static_cast<int>(i);
  }
  fail(source_, "no link named \"" + std::string(name) + "\"");
}

int ArmModel::joint_index(std::string_view name) const {
  for (size_t i = 0; i < joints_.size(); ++i) {
    if (joints_[i].name == name) return static_cast<int>(i);
  }
  fail(source_, "no joint named \"" + std::string(name) + "\"");
}

double ArmModel::total_mass() const {
  double mass = 0.0;
  for (const Link& link : links_) {
    if (link.inertial) mass += link.inertial->mass;
  }
  return mass;
}

JointPositions ArmModel::lower_limits() const {
  JointPositions q;
  for (int i = 0; i < kJointCount; ++i) q[i] = actuated_joint(i).lower;
  return q;
}

JointPositions ArmModel::upper_limits() const {
  JointPositions q;
  for (int i = 0; i < kJointCount; ++i) q[i] = actuated_joint(i).upper;
  return q;
}

}  // namespace braccio::model
