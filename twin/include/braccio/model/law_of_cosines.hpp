#pragma once
// The law of cosines (the lab report's carnotRule), computed so that thin triangles keep their
// precision: the sine comes from the triangle's area by Kahan's formula, not from acos.

#include <optional>

namespace braccio::model {

struct TriangleAngle {
  double cos = 1.0;
  double sin = 0.0;
  double radians() const;
};

/// The angle between the sides adjacent_a and adjacent_b of a triangle whose third side,
/// opposite the angle, is `opposite`. Empty if a side is not finite or not positive
/// (the opposite side may be 0), or if the sides break the triangle inequality by more than
/// rounding (1e-12 of the longest side); a triangle that closes only to rounding is flat.
std::optional<TriangleAngle> law_of_cosines(double opposite, double adjacent_a, double adjacent_b);

/// The area of the triangle with sides a, b, c by Kahan's formula, exact to rounding even for
/// flat triangles; empty if the sides do not close (beyond 1e-12 of the longest) or one is
/// negative or not finite.
std::optional<double> triangle_area(double a, double b, double c);

}  // namespace braccio::model
