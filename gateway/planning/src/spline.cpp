#include "braccio/planning/spline.hpp"

#include <Eigen/Sparse>
#include <Eigen/SparseLU>
#include <cmath>
#include <stdexcept>

namespace braccio::gateway {

CubicSplineCurve::CubicSplineCurve(const std::vector<Eigen::Vector3d>& points) : points_(points) {
  const int n = static_cast<int>(points.size()) - 1;  // pieces
  if (n < 1) throw std::invalid_argument("a spline needs at least 2 points");
  breaks_.assign(points.size(), 0.0);
  for (int i = 0; i < n; ++i) {
    if (!points[i].allFinite()) {
      throw std::invalid_argument("waypoints[" + std::to_string(i) + "] is not finite");
    }
    const double chord = (points[i + 1] - points[i]).norm();
    if (!std::isfinite(chord)) {
      throw std::invalid_argument("waypoints[" + std::to_string(i) + "] to [" +
                                  std::to_string(i + 1) + "] is too long to compute");
    }
    if (!(chord > 1e-9)) {
      throw std::invalid_argument("waypoints[" + std::to_string(i + 1) + "] repeats waypoints[" +
                                  std::to_string(i) + "]");
    }
    breaks_[i + 1] = breaks_[i] + std::sqrt(chord);
  }
  closed_ = n >= 3 && (points.front() - points.back()).norm() < 1e-9;
  second_.assign(points.size(), Eigen::Vector3d::Zero());
  if (n == 1) return;  // a straight line

  auto h = [&](int i) { return breaks_[i + 1] - breaks_[i]; };
  // Unknowns: the second derivatives M_0..M_n (closed: M_0..M_{n-1}, M_n = M_0).
  const int m = closed_ ? n : n + 1;
  Eigen::SparseMatrix<double> A(m, m);
  Eigen::MatrixXd b = Eigen::MatrixXd::Zero(m, 3);
  std::vector<Eigen::Triplet<double>> t;
  for (int i = 0; i < m; ++i) {
    if (!closed_ && (i == 0 || i == n)) {  // natural: M = 0 at the ends
      t.emplace_back(i, i, 1.0);
      continue;
    }
    const int prev = (i - 1 + n) % n;  // closed curves wrap around
    const int next = closed_ ? (i + 1) % n : i + 1;
    const double h0 = h(closed_ ? prev : i - 1);
    const double h1 = h(i);
    t.emplace_back(i, closed_ ? prev : i - 1, h0);
    t.emplace_back(i, i, 2.0 * (h0 + h1));
    t.emplace_back(i, next, h1);
    const Eigen::Vector3d& p_prev = closed_ && i == 0 ? points[n - 1] : points[i - 1];
    const Eigen::Vector3d rhs =
        6.0 * ((points[i + 1] - points[i]) / h1 - (points[i] - p_prev) / h0);
    b.row(i) = rhs.transpose();
  }
  A.setFromTriplets(t.begin(), t.end());
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
  lu.compute(A);
  if (lu.info() != Eigen::Success) {
    throw std::invalid_argument("the spline's system cannot be solved (" + lu.lastErrorMessage() +
                                ")");
  }
  const Eigen::MatrixXd M = lu.solve(b);
  if (!M.allFinite()) throw std::invalid_argument("the spline's system has no finite solution");
  for (int i = 0; i < m; ++i) second_[i] = M.row(i).transpose();
  if (closed_) second_[n] = second_[0];
}

int CubicSplineCurve::piece(double t) const {
  const int n = static_cast<int>(breaks_.size()) - 1;
  int i = 0;
  int lo = 0, hi = n - 1;
  while (lo <= hi) {  // the last piece whose start is <= t
    const int mid = (lo + hi) / 2;
    if (breaks_[mid] <= t) {
      i = mid;
      lo = mid + 1;
    } else {
      hi = mid - 1;
    }
  }
  return i;
}

Eigen::Vector3d CubicSplineCurve::operator()(double t) const {
  const int i = piece(t);
  const double h = breaks_[i + 1] - breaks_[i];
  const double a = (breaks_[i + 1] - t) / h;
  const double b = (t - breaks_[i]) / h;
  return a * points_[i] + b * points_[i + 1] +
         ((a * a * a - a) * second_[i] + (b * b * b - b) * second_[i + 1]) * (h * h / 6.0);
}

}  // namespace braccio::gateway
