#pragma once
// Polls a condition of a device under test (a stand, a chamber, a simulated device) until it
// holds or a timeout passes.
#include <chrono>
#include <functional>
#include <thread>

namespace fogcal::test {

/// Whether `done()` became true within `timeout`, asked every `poll`.
inline bool wait_for(const std::function<bool()>& done, std::chrono::milliseconds timeout = std::chrono::seconds(5),
                     std::chrono::milliseconds poll = std::chrono::milliseconds(5)) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (done()) return true;
    std::this_thread::sleep_for(poll);
  }
  return false;
}

}  // namespace fogcal::test
