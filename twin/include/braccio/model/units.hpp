#pragma once
// Unit conversions. The model works in SI (metres, radians) like the URDF and Bullet; people,
// the API and the lab report speak millimetres and degrees.

#include <numbers>

namespace braccio::model {

inline constexpr double kPi = std::numbers::pi;

constexpr double deg_to_rad(double deg) { return deg * (kPi / 180.0); }
constexpr double rad_to_deg(double rad) { return rad * (180.0 / kPi); }
constexpr double mm_to_m(double mm) { return mm * 1e-3; }
constexpr double m_to_mm(double m) { return m * 1e3; }

}  // namespace braccio::model
