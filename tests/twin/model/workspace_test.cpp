#include "braccio/model/workspace.hpp"

#include <gtest/gtest.h>

#include <limits>

#include "test_model.hpp"

namespace braccio::model {
namespace {

using testing::mm;

const Workspace& workspace() { return testing::braccio().workspace(); }

TEST(Workspace, IsTheLabReportsHemisphereMinusTheCylinder) {
  EXPECT_NEAR(workspace().radius, 0.400, 1e-15);
  EXPECT_NEAR(workspace().cylinder_radius, 0.120, 1e-15);
  EXPECT_NEAR(workspace().cylinder_height, 0.220, 1e-15);
  EXPECT_TRUE(inside_workspace(workspace(), mm(400, 0, 0)));   // on the sphere
  EXPECT_TRUE(inside_workspace(workspace(), mm(0, 0, 400)));   // above the cylinder
  EXPECT_TRUE(inside_workspace(workspace(), mm(120, 0, 0)));   // on the cylinder
  EXPECT_TRUE(inside_workspace(workspace(), mm(0, 50, 220)));  // on its lid
  EXPECT_TRUE(inside_workspace(workspace(), mm(-130, -130, 10)));
}

TEST(Workspace, SaysWhyAPointIsOutside) {
  EXPECT_EQ(*workspace_violation(workspace(), mm(500, 0, 0)),
            "target (500, 0, 0) mm is outside the workspace: 500 mm from the base, the radius "
            "is 400 mm");
  EXPECT_EQ(*workspace_violation(workspace(), mm(200, 0, -1)),
            "target (200, 0, -1) mm is below the table (z must be >= 0 mm)");
  EXPECT_EQ(*workspace_violation(workspace(), mm(50, 50, 100)),
            "target (50, 50, 100) mm is inside the cylinder around the base (radius 120 mm, "
            "height 220 mm) that the arm cannot reach");
  const auto nan = workspace_violation(workspace(), mm(std::nan(""), 0, 0));
  ASSERT_TRUE(nan);
  EXPECT_NE(nan->find("not a finite point"), std::string::npos);
}

}  // namespace
}  // namespace braccio::model
