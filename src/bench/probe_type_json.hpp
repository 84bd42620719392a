#pragma once
// Internal to fogcal_files and fogcal_bench (nlohmann-json is not in their public interface).
// The probe type (model::ProbeType) and the nominal scales along the probe axes as JSON: the run
// store's `runs.probe_type` (docs/run-store.md), a solution's and the coefficient file's
// `nominal` (a number when the three axes agree, as before per-axis scales, else [x, y, z]).

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>

#include "fogcal/model/probe_type.hpp"

namespace fogcal::bench {

/// One number if the three agree, else [x, y, z].
nlohmann::json per_axis_json(const Eigen::Vector3d& v);
/// A number (the three axes alike) or an array of 3 positive finite numbers; throws
/// std::runtime_error naming what is wrong.
Eigen::Vector3d per_axis_from_json(const nlohmann::json& j);

/// {"accel": {"counts_per_unit": [c0, c1, c2], "channels": ["+x", …]}, "gyro": {…},
///  "temperature_degc_per_count", "temperature_offset_degc"}, exact (doubles round-trip).
nlohmann::json probe_type_json(const model::ProbeType& type);
/// The inverse; throws std::runtime_error for anything probe_type_json does not produce or a
/// mapping that is not a signed permutation.
model::ProbeType probe_type_from_json(const nlohmann::json& j);

}  // namespace fogcal::bench
