#include "braccio/model/law_of_cosines.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "braccio/model/units.hpp"

namespace braccio::model {
namespace {

TEST(LawOfCosines, RightAndEquilateralTriangles) {
  const auto right = law_of_cosines(5.0, 3.0, 4.0);  // the angle between 3 and 4 faces 5
  ASSERT_TRUE(right);
  EXPECT_NEAR(right->radians(), kPi / 2, 1e-15);
  const auto equilateral = law_of_cosines(2.0, 2.0, 2.0);
  ASSERT_TRUE(equilateral);
  EXPECT_NEAR(equilateral->radians(), kPi / 3, 1e-15);
  EXPECT_NEAR(equilateral->cos, 0.5, 1e-15);
  EXPECT_NEAR(equilateral->sin, std::sqrt(3.0) / 2, 1e-15);
}

TEST(LawOfCosines, FlatTrianglesAreZeroOrStraight) {
  const auto stretched = law_of_cosines(250.0, 125.0, 125.0);  // arm fully stretched
  ASSERT_TRUE(stretched);
  EXPECT_DOUBLE_EQ(stretched->radians(), kPi);
  const auto folded = law_of_cosines(0.0, 125.0, 125.0);  // folded back on itself
  ASSERT_TRUE(folded);
  EXPECT_DOUBLE_EQ(folded->radians(), 0.0);
}

TEST(LawOfCosines, ThinTrianglesKeepTheirPrecision) {
  // acos loses half the digits near a flat triangle; the area formula does not. With sides
  // 1, 1 and 2 - 1e-10 the angle opposite the long side is pi - 2e-5 (to 1e-15).
  const double long_side = 2.0 - 1e-10;
  const double gap = 2.0 - long_side;  // exact (Sterbenz): the gap the triangle really has
  const auto thin = law_of_cosines(long_side, 1.0, 1.0);
  ASSERT_TRUE(thin);
  const double expected = kPi - 2.0 * std::asin(std::sqrt(gap * (4 - gap)) / 2.0);
  EXPECT_NEAR(thin->radians(), expected, 1e-15);
  // Folded nearly shut (an opposite side of 1e-5), acos of the cosine, as the lab report's
  // carnotRule does, keeps only half the digits; the area formula keeps them all.
  const double short_side = 1e-5;
  const auto folded = law_of_cosines(short_side, 1.0, 1.0);
  ASSERT_TRUE(folded);
  const double exact = 2.0 * std::asin(short_side / 2.0);
  const double naive = std::acos((1.0 + 1.0 - short_side * short_side) / 2.0);
  EXPECT_NEAR(folded->radians(), exact, 1e-20);
  EXPECT_GT(std::abs(naive - exact), 1e-13);
}

TEST(LawOfCosines, RefusesSidesThatDoNotCloseATriangle) {
  EXPECT_FALSE(law_of_cosines(260.0, 125.0, 125.0));  // beyond reach
  EXPECT_FALSE(law_of_cosines(1.0, 10.0, 5.0));       // a side longer than the other two
  EXPECT_FALSE(law_of_cosines(1.0, 0.0, 1.0));        // a degenerate adjacent side
  EXPECT_FALSE(law_of_cosines(1.0, -1.0, 1.0));
  EXPECT_FALSE(law_of_cosines(-1.0, 1.0, 1.0));
  EXPECT_FALSE(law_of_cosines(std::numeric_limits<double>::quiet_NaN(), 1.0, 1.0));
  EXPECT_FALSE(law_of_cosines(1.0, std::numeric_limits<double>::infinity(), 1.0));
}

TEST(LawOfCosines, AcceptsRoundingAtFullStretch) {
  // 125 + 125 computed in metres is 0.25 to rounding; a triangle that overshoots by one ulp
  // is flat, not refused.
  const double l = 0.125;
  EXPECT_TRUE(law_of_cosines(std::nextafter(2 * l, 1.0), l, l));
  EXPECT_FALSE(law_of_cosines(2 * l * (1 + 1e-9), l, l));
}

}  // namespace
}  // namespace braccio::model
