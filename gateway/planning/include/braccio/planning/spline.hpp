#pragma once
// The interpolating cubic spline curve of MATLAB's cscvn (the lab report's trajectories): one cubic
// spline per coordinate through every point, with the break sequence accumulating the square root
// of the chord lengths (cscvn's "centripetal" choice of chord-length parameters), natural end
// conditions for an open curve and periodic ones for a closed curve (first point == last point).

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

namespace braccio::gateway {

class CubicSplineCurve {
 public:
  /// Throws std::invalid_argument if there are fewer than 2 points, a point is not finite, two
  /// consecutive points coincide (the message names the index) or the system cannot be solved.
  explicit CubicSplineCurve(const std::vector<Eigen::Vector3d>& points);

  double end_parameter() const { return breaks_.back(); }
  const std::vector<double>& breaks() const { return breaks_; }
  Eigen::Vector3d operator()(double t) const;
  /// The piece of the break sequence t lies in.
  int piece(double t) const;
  bool closed() const { return closed_; }

 private:
  std::vector<double> breaks_;
  std::vector<Eigen::Vector3d> points_;
  std::vector<Eigen::Vector3d> second_;  // second derivatives at the breaks
  bool closed_ = false;
};

}  // namespace braccio::gateway
