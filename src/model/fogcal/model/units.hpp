#pragma once
// Unit conversions at the edges. Inside the code everything is SI: rad, s, m/s², rad/s.
// A value named x_deg is in degrees, x_deg_per_h in °/h, x_ppm in parts per million, ...

#include <numbers>

namespace fogcal::units {

inline constexpr double kPi = std::numbers::pi;
inline constexpr double kDeg = kPi / 180.0;             // rad per degree
inline constexpr double kArcmin = kDeg / 60.0;          // rad per arcminute
inline constexpr double kArcsec = kDeg / 3600.0;        // rad per arcsecond
inline constexpr double kHour = 3600.0;                 // s per hour
inline constexpr double kDegPerHour = kDeg / kHour;     // rad/s per °/h
inline constexpr double kStandardGravity = 9.80665;     // m/s² per g (ISO 80000-3); used only for µg / per-g units
inline constexpr double kMicroG = 1e-6 * kStandardGravity;  // m/s² per µg
inline constexpr double kPpm = 1e-6;
inline constexpr double kMicroRad = 1e-6;

// Allan-parameter units of the paper's Table 1.
inline constexpr double kDegPerRootHour = kDeg / 60.0;                  // rad/√s per °/√h  (√3600 s = 60)
inline constexpr double kDegPerHourPow1_5 = kDeg / (kHour * 60.0);      // rad/s^1.5 per °/h^1.5
inline constexpr double kDegPerHour2 = kDeg / (kHour * kHour);          // rad/s² per °/h²

}  // namespace fogcal::units
