// Internal to src/calib: independent jobs on a few threads.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <thread>
#include <vector>

namespace fogcal::calib::detail {

/// Calls job(i) once for every i in [0, count), on min(threads, count) threads, the caller's among
/// them; each thread takes the next i not yet taken, so jobs of unequal cost share out. If a job
/// throws, the jobs not yet begun are skipped and, once every thread has finished, the exception of
/// the lowest-numbered thread that caught one is rethrown here.
template <class Job>
void parallel_for(std::size_t count, int threads, const Job& job) {
  const auto n = static_cast<std::size_t>(std::clamp<std::ptrdiff_t>(threads, 1, static_cast<std::ptrdiff_t>(std::max<std::size_t>(count, 1))));
  std::atomic<std::size_t> next{0};
  std::atomic<bool> failed{false};
  std::vector<std::exception_ptr> errors(n);
  auto worker = [&](std::size_t t) {
    try {
      for (std::size_t i = next++; i < count && !failed; i = next++) job(i);
    } catch (...) {
      errors[t] = std::current_exception();
      failed = true;
    }
  };
  {
    std::vector<std::jthread> pool;
    for (std::size_t t = 1; t < n; ++t) pool.emplace_back(worker, t);
    worker(0);
  }
  for (const std::exception_ptr& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace fogcal::calib::detail
