// The URDF's inertias are those of each link's collision shape with the link's mass (uniform
// density), so that editing a shape or a mass without its inertia fails here.

#include <gtest/gtest.h>

#include <cmath>

#include "braccio/model/arm_model.hpp"
#include "test_model.hpp"

namespace braccio::model {
namespace {

Eigen::Matrix3d shape_inertia(const Shape& shape, double m) {
  Eigen::Vector3d diagonal = Eigen::Vector3d::Zero();
  switch (shape.kind) {
    case Shape::Kind::kBox: {
      const Eigen::Vector3d s = shape.box_size.cwiseProduct(shape.box_size);
      diagonal << m / 12 * (s.y() + s.z()), m / 12 * (s.x() + s.z()), m / 12 * (s.x() + s.y());
      break;
    }
    case Shape::Kind::kCylinder: {
      const double r2 = shape.radius * shape.radius, h2 = shape.length * shape.length;
      diagonal << m / 12 * (3 * r2 + h2), m / 12 * (3 * r2 + h2), m * r2 / 2;
      break;
    }
    case Shape::Kind::kSphere:
      diagonal.setConstant(0.4 * m * shape.radius * shape.radius);
      break;
  }
  return diagonal.asDiagonal();
}

TEST(UrdfConsistency, InertiasAreThoseOfTheShapes) {
  const ArmModel& model = testing::braccio();
  int checked = 0;
  for (const Link& link : model.links()) {
    if (!link.inertial) {
      EXPECT_TRUE(link.shapes.empty()) << link.name << " has a shape but no mass";
      continue;
    }
    ASSERT_EQ(link.shapes.size(), 1u) << link.name;
    const Shape& shape = link.shapes.front();
    EXPECT_TRUE(link.inertial->X_LC.isApprox(shape.X_LS, 1e-12))
        << link.name << ": the centre of mass is not the shape's centre";
    const Eigen::Matrix3d expected = shape_inertia(shape, link.inertial->mass);
    // The URDF writes 9 significant digits.
    EXPECT_TRUE(link.inertial->inertia.isApprox(expected, 1e-8))
        << link.name << ":\n"
        << link.inertial->inertia << "\nexpected\n"
        << expected;
    EXPECT_GT(link.inertial->mass, 0.0);
    ++checked;
  }
  EXPECT_EQ(checked, 8);  // base, turntable, upper arm, forearm, wrist, hand, two fingers
}

TEST(UrdfConsistency, EachServoIsCountedWithTheLinkThatCarriesIt) {
  // 792 g in all; 4 x 62 g SR431 and 2 x 27 g SR311. Each servo-carrying link weighs at least
  // its servo.
  const ArmModel& model = testing::braccio();
  const struct {
    const char* link;
    double servo_mass;
  } carriers[] = {{"base_link", 0.062}, {"turntable", 0.062}, {"upper_arm", 0.062},
                  {"forearm", 0.062},   {"wrist", 0.027},     {"hand", 0.027}};
  for (const auto& c : carriers) {
    const Link& link = model.links()[static_cast<size_t>(model.link_index(c.link))];
    EXPECT_GT(link.inertial->mass, c.servo_mass) << c.link;
  }
}

}  // namespace
}  // namespace braccio::model
