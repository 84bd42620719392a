#include "fogcal/bench/modbus_link.hpp"

#include <modbus/modbus.h>
#include <poll.h>

#include <algorithm>
#include <cerrno>
#include <stdexcept>
#include <thread>

namespace fogcal::bench {

using Clock = std::chrono::steady_clock;

std::string modbus_exception_name(int err) {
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

bool is_modbus_exception(int err) { return err >= EMBXILFUN && err <= EMBXGTAR; }

ModbusLink::ModbusLink(ModbusLinkSettings settings, std::string device, ModbusLinkCounters& counters, Raise raise,
                       std::function<void()> reconnect)
    : settings_(std::move(settings)),
      device_(std::move(device)),
      counters_(counters),
      raise_(std::move(raise)),
      reconnect_(std::move(reconnect)) {
  uri_ = parse_link_uri(settings_.uri, settings_.role);
  if (uri_.is_tcp()) uri_.host = ipv4_address(uri_);  // libmodbus 3.1.6 takes no host name
  ctx_ = uri_.is_tcp() ? modbus_new_tcp(uri_.host.c_str(), uri_.port)
                       : modbus_new_rtu(uri_.device.c_str(), uri_.baud, uri_.parity, uri_.data_bits, uri_.stop_bits);
  if (!ctx_) throw InputError(settings_.uri + ": libmodbus cannot make a context: " + modbus_strerror(errno));
  modbus_set_slave(ctx_, settings_.unit_id);
  modbus_set_error_recovery(ctx_, MODBUS_ERROR_RECOVERY_NONE);  // never ..._LINK: it retries forever
  const auto ms = settings_.timeout.count();
  modbus_set_response_timeout(ctx_, static_cast<std::uint32_t>(ms / 1000), static_cast<std::uint32_t>(ms % 1000) * 1000);
  if (!uri_.is_tcp()) modbus_set_byte_timeout(ctx_, 0, 50'000);
}

ModbusLink::~ModbusLink() {
  modbus_close(ctx_);
  modbus_free(ctx_);
}

void ModbusLink::event(const std::string& line) const noexcept {
  if (!events_) return;
  try {
    events_(line);
  } catch (...) {  // reporting must never stop a request, a recovery or a quick stop
  }
}

void ModbusLink::close() noexcept {
  modbus_close(ctx_);
  connected_ = false;
}

void ModbusLink::raise(Failure why, const std::string& message) const {
  raise_(why, message);
  throw std::logic_error(message);  // a Raise that returned: still never go on
}

ModbusLink::Failure ModbusLink::classify(int err) const {
  if (is_modbus_exception(err)) return Failure::Exception;
  switch (err) {
    case ETIMEDOUT:
    case EMBBADCRC:
    case EMBBADDATA:
    case EMBBADEXC:
    case EMBUNKEXC:
    case EMBMDATA:
    case EMBBADSLAVE:
      return Failure::Timeout;  // no reply, or one out of step: flush or reconnect
    default:
      return Failure::Lost;     // ECONNRESET, EPIPE, ECONNREFUSED, EBADF, EIO, ...
  }
}

std::string ModbusLink::failure_words(Failure why) const {
  return why == Failure::Timeout ? "no reply within " + std::to_string(settings_.timeout.count()) + " ms"
                                 : std::string("link lost");
}

void ModbusLink::recover(Failure why) {
  if (why == Failure::Timeout) ++counters_.timeouts;
  if (!uri_.is_tcp() && why == Failure::Timeout && connected_) {
    // A late reply must not be taken for the next one: discard input until the line is quiet
    // for one response timeout (at most four).
    const int fd = modbus_get_socket(ctx_);
    const auto deadline = Clock::now() + 4 * settings_.timeout;
    for (;;) {
      modbus_flush(ctx_);
      pollfd p{fd, POLLIN, 0};
      if (fd < 0 || ::poll(&p, 1, static_cast<int>(settings_.timeout.count())) <= 0) break;
      if (p.revents & (POLLHUP | POLLERR | POLLNVAL)) {
        close();
        break;
      }
      if (Clock::now() > deadline) break;
    }
    modbus_flush(ctx_);
    return;
  }
  // TCP after a timeout, or any lost link: a fresh connection (a late reply goes to the old one).
  close();
}

void ModbusLink::report_failure(const std::string& what, Failure why, int err, int attempt) const {
  std::string line = device_ + ": " + what + ": " + failure_words(why);
  line += std::string(" (") + modbus_strerror(err) + "), attempt " + std::to_string(attempt + 1) + " of " +
          std::to_string(settings_.retries + 1);
  if (attempt < settings_.retries)
    line += !uri_.is_tcp() && why == Failure::Timeout ? "; line flushed, retrying" : "; reconnecting, retrying";
  else
    line += "; giving up";
  event(line);
}

void ModbusLink::establish(bool reconnect, const std::string& bringing_up, const std::function<void()>& bring_up) {
  auto backoff = settings_.backoff;
  // What the last attempt saw: the connection refused or timed out, or a connection made whose
  // bring-up then failed (a device that accepts but does not answer is not "cannot connect").
  std::string last;
  for (int attempt = 1; attempt <= settings_.reconnect_attempts; ++attempt) {
    close();
    if (modbus_connect(ctx_) == 0) {
      try {
        bring_up();
        connected_ = true;
        ever_connected_ = true;
        if (reconnect) {
          ++counters_.reconnects;
          event(device_ + ": reconnected (connect attempt " + std::to_string(attempt) + ")");
        }
        return;
      } catch (const BringUpFailure& f) {
        last = "connected, but " + bringing_up + " failed: " + modbus_strerror(f.err);
      } catch (...) {
        close();
        throw;
      }
    } else {
      last = modbus_strerror(errno);
    }
    close();
    event(device_ + ": " + (reconnect ? "reconnect" : "connect") + " attempt " + std::to_string(attempt) + " of " +
          std::to_string(settings_.reconnect_attempts) + " failed (" + last + ")" +
          (attempt < settings_.reconnect_attempts ? "; next in " + std::to_string(backoff.count()) + " ms" : ""));
    if (attempt < settings_.reconnect_attempts) {
      std::this_thread::sleep_for(backoff);
      backoff = std::min(backoff * 2, std::chrono::milliseconds(5000));
    }
  }
  raise(Failure::Lost, device_ + ": no working connection after " + std::to_string(settings_.reconnect_attempts) +
                           " attempts; the last: " + last);
}

void ModbusLink::bring_up_request(const std::function<int()>& request, const OnException& on_exception) {
  ++counters_.requests;
  if (request() >= 0) return;
  const int err = errno;
  if (is_modbus_exception(err)) {
    on_exception(err);
    throw std::logic_error(device_ + ": an exception reply not handled");
  }
  if (classify(err) == Failure::Timeout) ++counters_.timeouts;
  throw BringUpFailure{err};
}

int ModbusLink::transact(const std::string& what, const std::function<int()>& request, const OnException& on_exception) {
  int err = 0;
  Failure last = Failure::Timeout;
  for (int attempt = 0; attempt <= settings_.retries; ++attempt) {
    if (attempt > 0) ++counters_.retries;
    if (!connected_) reconnect_();
    ++counters_.requests;
    const int rc = request();
    if (rc >= 0) return rc;
    err = errno;
    last = classify(err);
    if (last == Failure::Exception) {
      on_exception(err);
      throw std::logic_error(device_ + ": " + what + ": an exception reply not handled");
    }
    recover(last);
    report_failure(what, last, err, attempt);
  }
  raise(last, device_ + ": " + what + ": " + failure_words(last) + " after " + std::to_string(settings_.retries + 1) +
                  " attempts (" + modbus_strerror(err) + ")");
}

}  // namespace fogcal::bench
