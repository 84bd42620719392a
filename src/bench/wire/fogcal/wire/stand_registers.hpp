#pragma once
// The stand's Modbus register map (holding registers), docs/turntable-modbus.md.
// Shared by the application's Modbus turntable driver and by fogcal-sim.

#include <cstdint>

namespace fogcal::wire::stand {

inline constexpr std::uint16_t kMagic = 0xF0CA;
inline constexpr std::uint16_t kMapVersion = 1;
inline constexpr int kDefaultUnitId = 1;

// Global block.
namespace reg {
inline constexpr int kMagic = 0;            // ro  0xF0CA
inline constexpr int kMapVersion = 1;       // ro  1
inline constexpr int kAxisCount = 2;        // ro  1 or 3
inline constexpr int kWordOrder = 3;        // ro  WordOrder of every 32-bit value (0 ABCD ... 3 DCBA)
inline constexpr int kHeartbeat = 4;        // ro  +1 every 100 ms of wall time, wraps at 65536
inline constexpr int kWatchdogMs = 5;       // rw  client watchdog timeout, ms of wall time, 0 = off
inline constexpr int kWatchdogKick = 6;     // rw  any write here (or any accepted write) feeds the watchdog
inline constexpr int kGlobalStatus = 7;     // ro  GlobalStatus bits
inline constexpr int kGlobalCommand = 8;    // rw  GlobalCommand value, acts on write, reads 0
inline constexpr int kCountsPerRev = 9;     // ro  u32 (2 registers) encoder counts per revolution
inline constexpr int kGlobalEnd = 11;       // one past the last global register

inline constexpr int kAxisBase = 100;       // axis a's block starts at kAxisBase + kAxisStride * a
inline constexpr int kAxisStride = 100;

// Offsets within an axis block. Registers +0 .. +10 are writable, the rest read-only.
inline constexpr int kTarget = 0;           // f32 deg        target position (position mode)
inline constexpr int kVelocity = 2;         // f32 deg/s      profile velocity, 0 = axis maximum
inline constexpr int kAcceleration = 4;     // f32 deg/s²     profile acceleration, 0 = axis maximum
inline constexpr int kRateDemand = 6;       // f32 deg/s      rate demand (rate mode)
inline constexpr int kMode = 8;             // u16 Mode
inline constexpr int kControl = 9;          // u16 Control bits
inline constexpr int kCommandSeq = 10;      // u16 a write with a new value executes the command
inline constexpr int kWritableEnd = 11;
inline constexpr int kCommandAck = 11;      // u16 echo of the last accepted command sequence number
inline constexpr int kStatus = 12;          // u16 Status bits
inline constexpr int kFaultCode = 13;       // u16 FaultCode (latched until fault reset)
inline constexpr int kActualPosition = 14;  // f32 deg        from the encoder (multi-turn)
inline constexpr int kActualVelocity = 16;  // f32 deg/s
inline constexpr int kEncoderCounts = 18;   // i32 counts     raw encoder, wraps modulo 2^32
inline constexpr int kSoftLimitMin = 20;    // f32 deg
inline constexpr int kSoftLimitMax = 22;    // f32 deg
inline constexpr int kMaxVelocity = 24;     // f32 deg/s
inline constexpr int kMaxAcceleration = 26; // f32 deg/s²
inline constexpr int kInPositionWindow = 28;// f32 arcsec
inline constexpr int kAxisBlockSize = 30;

inline constexpr int axis_base(int axis) { return kAxisBase + kAxisStride * axis; }
}  // namespace reg

enum class Mode : std::uint16_t { Off = 0, Position = 1, Rate = 2, Home = 3 };

namespace control {
inline constexpr std::uint16_t kEnable = 1u << 0;      // level: drive enabled
inline constexpr std::uint16_t kExecute = 1u << 1;     // start the motion of the current mode
inline constexpr std::uint16_t kStop = 1u << 2;        // decelerate at the profile acceleration
inline constexpr std::uint16_t kQuickStop = 1u << 3;   // decelerate at the emergency deceleration
inline constexpr std::uint16_t kFaultReset = 1u << 4;  // clear a latched fault (not an e-stop)
inline constexpr std::uint16_t kAll = 0x1F;
}  // namespace control

namespace status {
inline constexpr std::uint16_t kEnabled = 1u << 0;
inline constexpr std::uint16_t kMoving = 1u << 1;
inline constexpr std::uint16_t kInPosition = 1u << 2;
inline constexpr std::uint16_t kHomed = 1u << 3;
inline constexpr std::uint16_t kFault = 1u << 4;
inline constexpr std::uint16_t kEStop = 1u << 5;
inline constexpr std::uint16_t kSoftLimitMin = 1u << 6;
inline constexpr std::uint16_t kSoftLimitMax = 1u << 7;
inline constexpr std::uint16_t kRateStable = 1u << 8;
inline constexpr std::uint16_t kWatchdogTripped = 1u << 9;
inline constexpr std::uint16_t kHoming = 1u << 10;
}  // namespace status

namespace global_status {
inline constexpr std::uint16_t kEStop = 1u << 0;
inline constexpr std::uint16_t kWatchdogTripped = 1u << 1;
}  // namespace global_status

enum class GlobalCommand : std::uint16_t { None = 0, EStop = 1, EStopReset = 2 };

enum class FaultCode : std::uint16_t {
  None = 0,
  SettleTimeout = 1,   // the axis did not come into the in-position window in time
  SoftLimit = 2,       // rate mode ran into a soft limit
  Watchdog = 3,        // client watchdog expired: quick stop
  EStop = 4,           // e-stop pressed
  Drive = 16,          // drive fault (amplifier, encoder); injected codes are >= 16
};

/// A fault code's name as docs/turntable-modbus.md gives it, for messages ("fault code 3
/// (watchdog)"): "none", "settle timeout", "soft limit", "watchdog", "e-stop", "drive fault"
/// (16 and above), "reserved" (5 … 15).
inline const char* fault_code_name(std::uint16_t code) {
  switch (static_cast<FaultCode>(code)) {
    case FaultCode::None: return "none";
    case FaultCode::SettleTimeout: return "settle timeout";
    case FaultCode::SoftLimit: return "soft limit";
    case FaultCode::Watchdog: return "watchdog";
    case FaultCode::EStop: return "e-stop";
    default: return code >= static_cast<std::uint16_t>(FaultCode::Drive) ? "drive fault" : "reserved";
  }
}

}  // namespace fogcal::wire::stand
