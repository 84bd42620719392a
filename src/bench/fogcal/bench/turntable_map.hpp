#pragma once
// Register-map files (TOML), docs/turntable-maps.md: a stand's Modbus map described as data, so
// that fogcal drives a PLC or servo drive whose map it did not define. Named by the bench file
// (`[turntable] map = "FILE"`), or written inline as its `[turntable.map]`; read by fogcal-sim
// with `--map FILE`.

#include <string>

#include "fogcal/bench/input_error.hpp"
#include "fogcal/wire/register_map.hpp"

namespace fogcal::bench {

/// The name that selects fogcal's own map v1 (docs/turntable-modbus.md), the default.
inline constexpr const char* kBuiltinMapV1 = "fogcal-v1";

/// Reads and checks a map file. Throws InputError ("FILE:LINE: field: what").
wire::map::RegisterMap load_turntable_map(const std::string& path);
wire::map::RegisterMap parse_turntable_map(const std::string& text, const std::string& source);

}  // namespace fogcal::bench
