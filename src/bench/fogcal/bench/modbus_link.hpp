#pragma once
// One Modbus client link (libmodbus, TCP or RTU), as the stand's and the chamber's drivers both
// need it (docs/turntable-driver.md, docs/reliability.md): one context per link (per thread), a
// response timeout on every request; after a timeout a flush until the line is quiet (RTU) or a
// fresh connection (TCP) before the next request; after a lost link (ECONNRESET, EPIPE, …)
// modbus_close + modbus_connect with bounded attempts and doubling backoff (at most 5 s); each
// connection made is brought up by the driver's own check (identity, first read) before it
// counts as connected; every timeout, retry, failed connect and reconnect goes to the event sink
// and the counters.
//
// What the link does not know is the device: its name for messages, its errors (a `Raise` the
// driver gives throws them) and what a Modbus exception reply means to it.
//
// Not thread-safe: one ModbusLink (one libmodbus context) per thread.

#include <chrono>
#include <cstdint>
#include <functional>
#include <string>

#include "fogcal/bench/link_uri.hpp"

typedef struct _modbus modbus_t;

namespace fogcal::bench {

/// How a link retries and reconnects (the bench file's [turntable] and [chamber] fields).
struct ModbusLinkSettings {
  std::string uri;
  LinkRole role = LinkRole::Stand;
  int unit_id = 1;
  std::chrono::milliseconds timeout{500};   // response timeout of every request
  int retries = 3;                          // further attempts of one request
  std::chrono::milliseconds backoff{100};   // first pause before a reconnect, doubled each attempt
  int reconnect_attempts = 5;               // modbus_connect attempts per (re)connect
};

/// The link fields of a bench file's [turntable] or [chamber] (TurntableConfig, ChamberConfig).
template <class Config>
ModbusLinkSettings link_settings(const Config& c, LinkRole role) {
  return {c.uri, role, c.unit_id, c.timeout, c.retries, c.backoff, c.reconnect_attempts};
}

/// Counters since construction, for logs and tests (the drivers' counters extend them).
struct ModbusLinkCounters {
  std::uint64_t requests = 0;     // requests sent (each attempt counts)
  std::uint64_t timeouts = 0;     // requests that timed out (or got an out-of-step reply)
  std::uint64_t reconnects = 0;   // successful reconnects after the first connect
  std::uint64_t retries = 0;      // repeated attempts of a request
};

class ModbusLink {
 public:
  /// Why a request failed: no reply (or one out of step), the link lost, or a Modbus exception.
  enum class Failure { Timeout, Lost, Exception };
  /// Throws the driver's error for a request or connect that failed for good (`why` is Timeout
  /// or Lost). Must throw.
  using Raise = std::function<void(Failure why, const std::string& message)>;
  /// What an exception reply `err` (EMBX…) means to the driver. Must throw.
  using OnException = std::function<void(int err)>;
  /// A link failure while a new connection is brought up: establish() tries again.
  struct BringUpFailure {
    int err;
  };
  using EventSink = std::function<void(const std::string&)>;

  /// `settings.uri` is parsed for its role (InputError naming the URI and the field). `device`
  /// names the device in every message ("stand 'bench-a' (modbus tcp://… unit 1)"); `reconnect`
  /// is the driver's own reconnect (establish(true, …) with its bring-up), called before an
  /// attempt of a request when the link is down. Does not connect. `counters` outlives the link.
  ModbusLink(ModbusLinkSettings settings, std::string device, ModbusLinkCounters& counters, Raise raise,
             std::function<void()> reconnect);
  ~ModbusLink();
  ModbusLink(const ModbusLink&) = delete;
  ModbusLink& operator=(const ModbusLink&) = delete;

  modbus_t* context() const { return ctx_; }
  bool connected() const { return connected_; }
  bool ever_connected() const { return ever_connected_; }
  bool is_tcp() const { return uri_.is_tcp(); }
  /// Adjustable, e.g. to fail fast on the way to a hold.
  ModbusLinkSettings& settings() { return settings_; }
  const ModbusLinkSettings& settings() const { return settings_; }
  const std::string& device() const { return device_; }

  void set_event_sink(EventSink sink) { events_ = std::move(sink); }
  /// Sends one line to the sink; an exception from it is ignored.
  void event(const std::string& line) const noexcept;

  void close() noexcept;
  /// Connects until `bring_up` (run on each connection made) returns; bounded attempts with
  /// doubling backoff. `bring_up` throws BringUpFailure for a link failure (tried again; the
  /// message says `connected, but <bringing_up> failed: …`); any other exception closes the
  /// connection and propagates. Raises Lost when no attempt brings the link up.
  void establish(bool reconnect, const std::string& bringing_up, const std::function<void()>& bring_up);
  /// One request of a bring-up, never retried: counted; an exception reply goes to
  /// `on_exception`, any other failure throws BringUpFailure.
  void bring_up_request(const std::function<int()>& request, const OnException& on_exception);

  /// Runs `request` (libmodbus' rc, < 0 on error with errno set) with retries and recovery,
  /// reconnecting first where the link is down. `what` names the request in messages (after the
  /// device). Returns the rc; an exception reply goes to `on_exception`; raises Timeout or Lost
  /// after the last attempt.
  int transact(const std::string& what, const std::function<int()>& request, const OnException& on_exception);

  Failure classify(int err) const;
  /// After a failed request: counts a timeout, then flushes (RTU after a timeout) or closes.
  void recover(Failure why);
  /// Reports failed attempt `attempt` (from 0) of `what` to the event sink.
  void report_failure(const std::string& what, Failure why, int err, int attempt) const;
  /// "no reply within 500 ms" or "link lost".
  std::string failure_words(Failure why) const;
  [[noreturn]] void raise(Failure why, const std::string& message) const;

 private:
  ModbusLinkSettings settings_;
  LinkUri uri_;  // settings_.uri parsed; a TCP host resolved to its IPv4 address
  std::string device_;
  ModbusLinkCounters& counters_;
  Raise raise_;
  std::function<void()> reconnect_;
  EventSink events_;
  modbus_t* ctx_ = nullptr;
  bool connected_ = false;       // a connection made and brought up
  bool ever_connected_ = false;
};

/// "SERVER DEVICE FAILURE (exception 04)" for a Modbus exception, libmodbus' text otherwise.
std::string modbus_exception_name(int err);
/// Whether `err` (errno after a libmodbus call) is a Modbus exception reply.
bool is_modbus_exception(int err);

}  // namespace fogcal::bench
