#include "braccio/model/law_of_cosines.hpp"

#include <algorithm>
#include <cmath>

namespace braccio::model {

double TriangleAngle::radians() const { return std::atan2(sin, cos); }

std::optional<double> triangle_area(double side_a, double side_b, double side_c) {
  if (!std::isfinite(side_a) || !std::isfinite(side_b) || !std::isfinite(side_c) || side_a < 0 ||
      side_b < 0 || side_c < 0) {
    return std::nullopt;
  }
  // Kahan: with sides sorted a >= b >= c, 16 area^2 =
  // (a + (b + c)) (c - (a - b)) (c + (a - b)) (a + (b - c)), each factor exact enough.
  double a = side_a, b = side_b, c = side_c;
  if (a < b) std::swap(a, b);
  if (b < c) std::swap(b, c);
  if (a < b) std::swap(a, b);
  const double gap = c - (a - b);  // < 0: the sides do not close
  if (gap < -1e-12 * a) return std::nullopt;
  const double product = (a + (b + c)) * std::max(gap, 0.0) * (c + (a - b)) * (a + (b - c));
  return 0.25 * std::sqrt(product);
}

std::optional<TriangleAngle> law_of_cosines(double opposite, double adjacent_a, double adjacent_b) {
  if (!(adjacent_a > 0) || !(adjacent_b > 0)) return std::nullopt;
  const std::optional<double> area = triangle_area(opposite, adjacent_a, adjacent_b);
  if (!area) return std::nullopt;

  TriangleAngle angle;
  angle.sin = std::min(1.0, 2.0 * *area / (adjacent_a * adjacent_b));
  angle.cos = std::clamp((adjacent_a * adjacent_a + adjacent_b * adjacent_b - opposite * opposite) /
                             (2.0 * adjacent_a * adjacent_b),
                         -1.0, 1.0);
  return angle;
}

}  // namespace braccio::model
