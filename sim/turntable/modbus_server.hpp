#pragma once
// fogcal-sim's Modbus side: a device (the stand controller, the chamber controller) served over
// Modbus TCP (a listening socket) and RTU (a pty), one poll loop over every connection, with the
// faults the control port injects (late or dropped replies, disconnects, a controller restart).
// docs/turntable-modbus.md, docs/chamber-modbus.md.

#include <modbus/modbus.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <mutex>
#include <string>
#include <vector>

namespace fogcal::sim {

/// What a ModbusServer serves: by default one register image, the same in the holding and the
/// input registers (a map says which one each value is read from); a device with coils and
/// discrete inputs too (fogcal-sim's stand on a described map, MappedStand) says its four tables'
/// sizes and fills them itself.
class ModbusDevice {
 public:
  using Clock = std::chrono::steady_clock;
  virtual ~ModbusDevice() = default;
  /// Handles one Modbus request PDU (function code first). Returns 0 when the request is good
  /// (writes applied), else the Modbus exception code to answer with.
  virtual int handle(const std::uint8_t* pdu, int length, Clock::time_point now) = 0;
  /// Fills the register image (register_count() registers) for a reply.
  virtual void fill(std::uint16_t* registers) const = 0;
  virtual int register_count() const = 0;
  /// The sizes of the coils, discrete inputs, holding and input registers served.
  virtual std::array<int, 4> table_sizes() const { return {0, 0, register_count(), register_count()}; }
  /// Fills every table for a reply: the register image, in the holding and the input registers.
  virtual void fill(modbus_mapping_t* mapping) const {
    fill(mapping->tab_registers);
    std::copy_n(mapping->tab_registers, register_count(), mapping->tab_input_registers);
  }
};

class ModbusServer {
 public:
  using Clock = std::chrono::steady_clock;

  /// Listens on host:port (0: a free port) and opens the RTU pty (answering as `unit_id`). `lock`
  /// guards `device` (and whatever else its requests touch, the World). Throws std::runtime_error.
  ModbusServer(std::mutex& lock, ModbusDevice& device, const std::string& host, int port, int unit_id);
  ~ModbusServer();
  ModbusServer(const ModbusServer&) = delete;
  ModbusServer& operator=(const ModbusServer&) = delete;

  int tcp_port() const;
  const std::string& rtu_path() const { return rtu_path_; }

  /// Serves until `stop` is set (the loop of one thread).
  void run(const std::atomic<bool>& stop);

  // Faults, from any thread (the control port).
  /// The next `count` replies are sent `ms` late (the requests are applied at once).
  void delay_replies(int ms, int count);
  /// The next `count` requests get no reply and are not applied.
  void drop_requests(int count);
  /// Closes every TCP connection.
  void disconnect_clients();
  /// A controller restart as the wire sees it: connections closed, refused (TCP) or unheard (RTU)
  /// for `ms` ms. The caller power-cycles the StandController.
  void restart(int ms);

  struct Counters {
    std::uint64_t requests = 0, dropped = 0, delayed = 0, exceptions = 0;
    std::uint64_t connections = 0;  // TCP connections accepted
  };
  Counters counters() const;

 private:
  struct Pending {
    Clock::time_point due;
    std::vector<std::uint8_t> bytes;
  };
  /// A TCP client, or the RTU line (its fd is the pty master while a client holds the line open).
  struct Connection {
    int fd = -1;
    bool is_rtu = false;
    std::deque<Pending> pending;  // late replies; the connection is not read while any is due
  };

  /// Serves one request on `c`; false when the (TCP) connection is gone.
  bool serve(Connection& c);
  /// Writes `bytes` to `c`; false when a TCP connection is gone (a pty client may come and go).
  bool send(const Connection& c, const std::vector<std::uint8_t>& bytes) const;
  /// Sends the late replies that are due by `now`; false when the connection is gone.
  bool flush_due(Connection& c, Clock::time_point now);
  void accept_client(bool restarting);
  void close_clients();

  std::mutex& lock_;
  ModbusDevice& device_;
  int listen_fd_ = -1, rtu_master_ = -1;
  std::string rtu_path_;
  modbus_t* tcp_ = nullptr;  // codecs only: the sockets are ours
  modbus_t* rtu_ = nullptr;
  modbus_mapping_t* mapping_ = nullptr;
  int capture_[2] = {-1, -1};  // libmodbus writes its reply here; we send it (now or late)

  Connection line_;
  std::vector<Connection> clients_;
  Clock::time_point restart_until_{};

  std::atomic<int> delay_ms_{0}, delay_count_{0}, drop_count_{0};
  std::atomic<bool> disconnect_{false};
  std::atomic<int> restart_ms_{-1};
  std::atomic<std::uint64_t> requests_{0}, dropped_{0}, delayed_{0}, exceptions_{0}, connections_{0};
};

}  // namespace fogcal::sim
