#include "fogcal/bench/probe_reader.hpp"

#include "fogcal/bench/probe_frame.hpp"

#include <string>
#include <utility>

namespace fogcal::bench {

namespace {
using Clock = std::chrono::steady_clock;
constexpr std::chrono::milliseconds kSlice{20};  // how often the reading thread looks at stop()

ProbeLinkError stalled(const ProbeLink& link, std::chrono::milliseconds timeout) {
  return ProbeLinkError(ProbeLinkError::Kind::Timeout,
                        "probe " + link.describe() + " stalled: no frame for " + std::to_string(timeout.count()) + " ms");
}
}  // namespace

HostClock steady_host_clock() {
  return [] { return std::chrono::duration<double>(Clock::now().time_since_epoch()).count(); };
}

ProbeReader::ProbeReader(ProbeLink& link, HostClock clock, std::chrono::milliseconds stall_timeout, bool threaded,
                         model::ProbeType type)
    : link_(link), clock_(std::move(clock)), stall_timeout_(stall_timeout), threaded_(threaded), type_(std::move(type)) {}

ProbeReader::~ProbeReader() { stop(); }

void ProbeReader::start() {
  stop();
  std::lock_guard lock(mutex_);
  error_ = nullptr;
  stop_ = false;
  running_ = true;
  if (threaded_) thread_ = std::thread([this] { loop(); });
}

void ProbeReader::stop() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  if (thread_.joinable()) thread_.join();
  std::lock_guard lock(mutex_);
  running_ = false;
}

std::deque<ReceivedFrame> ProbeReader::drain() {
  std::lock_guard lock(mutex_);
  error_ = nullptr;
  return std::exchange(queue_, {});
}

std::vector<wire::probe::AttitudeFrame> ProbeReader::drain_attitude() {
  std::lock_guard lock(mutex_);
  return std::exchange(attitude_, {});
}

void ProbeReader::loop() {
  auto last_frame = Clock::now();
  for (;;) {
    {
      std::lock_guard lock(mutex_);
      if (stop_) return;
    }
    try {
      std::optional<wire::probe::DataFrame> f = link_.next_frame(kSlice);
      std::vector<wire::probe::AttitudeFrame> attitude = link_.take_attitude_frames();
      std::lock_guard lock(mutex_);
      attitude_.insert(attitude_.end(), attitude.begin(), attitude.end());
      if (f) {
        ReceivedFrame r{to_probe_frame(*f, type_), clock_(), link_.stats(), std::exchange(attitude_, {})};
        last_frame = Clock::now();
        queue_.push_back(std::move(r));
        arrived_.notify_one();
      } else if (Clock::now() - last_frame >= stall_timeout_) {
        throw stalled(link_, stall_timeout_);
      }
    } catch (...) {
      std::lock_guard lock(mutex_);
      error_ = std::current_exception();
      running_ = false;
      arrived_.notify_one();
      return;
    }
  }
}

std::optional<ReceivedFrame> ProbeReader::next(std::chrono::milliseconds wait) {
  if (!threaded_) {
    if (!running_) throw ProbeLinkError(ProbeLinkError::Kind::ConnectionLost, "probe " + link_.describe() + ": not being read");
    std::optional<wire::probe::DataFrame> f = link_.next_frame(stall_timeout_);
    if (!f) throw stalled(link_, stall_timeout_);
    return ReceivedFrame{to_probe_frame(*f, type_), clock_(), link_.stats(), link_.take_attitude_frames()};
  }
  std::unique_lock lock(mutex_);
  arrived_.wait_for(lock, wait, [&] { return !queue_.empty() || error_ || !running_; });
  if (!queue_.empty()) {
    ReceivedFrame r = queue_.front();
    queue_.pop_front();
    return r;
  }
  if (error_) {
    std::exception_ptr e = error_;
    error_ = nullptr;
    std::rethrow_exception(e);
  }
  if (!running_) throw ProbeLinkError(ProbeLinkError::Kind::ConnectionLost, "probe " + link_.describe() + ": not being read");
  return std::nullopt;
}

std::size_t ProbeReader::queued() const {
  std::lock_guard lock(mutex_);
  return queue_.size();
}

}  // namespace fogcal::bench
