#pragma once
// What the Modbus turntable driver's two files share (map v1 in modbus_turntable.cpp, described
// maps in modbus_turntable_mapped.cpp). Private to src/bench.

#include <sstream>
#include <string>

namespace fogcal::bench::detail {

inline std::string fmt(double v) {
  std::ostringstream s;
  s.precision(6);
  s << v;
  return s.str();
}

}  // namespace fogcal::bench::detail
