#pragma once
// The map reader over a parsed TOML table, for the bench file's inline [turntable.map]. Private
// to src/bench.

#include <toml++/toml.h>

#include <string>

#include "fogcal/wire/register_map.hpp"
#include "toml_reader.hpp"

namespace fogcal::bench::detail {

/// The map in `t` (a map file's root, or a bench file's [turntable.map]); `where` prefixes the
/// field names in errors ("" or "turntable.map").
wire::map::RegisterMap read_turntable_map(const TomlReader& r, const toml::table& t, const std::string& where);

}  // namespace fogcal::bench::detail
