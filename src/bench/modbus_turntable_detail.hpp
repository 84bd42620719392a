#pragma once
// What the Modbus turntable driver's two files share (map v1 in modbus_turntable.cpp, described
// maps in modbus_turntable_mapped.cpp). Private to src/bench.

#include <modbus/modbus.h>

#include <sstream>
#include <string>

namespace fogcal::bench::detail {

inline std::string exception_name(int err) {
  switch (err) {
    case EMBXILFUN: return "ILLEGAL FUNCTION (exception 01)";
    case EMBXILADD: return "ILLEGAL DATA ADDRESS (exception 02)";
    case EMBXILVAL: return "ILLEGAL DATA VALUE (exception 03)";
    case EMBXSFAIL: return "SERVER DEVICE FAILURE (exception 04)";
    case EMBXACK: return "ACKNOWLEDGE (exception 05)";
    case EMBXSBUSY: return "SERVER DEVICE BUSY (exception 06)";
    case EMBXNACK: return "NEGATIVE ACKNOWLEDGE (exception 07)";
    case EMBXMEMPAR: return "MEMORY PARITY ERROR (exception 08)";
    case EMBXGPATH: return "GATEWAY PATH UNAVAILABLE (exception 0A)";
    case EMBXGTAR: return "GATEWAY TARGET FAILED TO RESPOND (exception 0B)";
    default: return modbus_strerror(err);
  }
}

inline bool is_exception(int err) { return err >= EMBXILFUN && err <= EMBXGTAR; }

inline std::string fmt(double v) {
  std::ostringstream s;
  s.precision(6);
  s << v;
  return s.str();
}


}  // namespace fogcal::bench::detail
