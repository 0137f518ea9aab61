// Internal to the rendering sources: how many threads a cast or an image uses, and running a body
// on that many threads (the calling one among them) with the first failure rethrown.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <thread>
#include <vector>

namespace rtsceres::detail {

/// Below this many rays or pixels per thread, starting a thread costs more than it saves.
constexpr std::size_t kWorkPerThread = 16384;

/// The threads for `count` rays or pixels: `threads` (<= 0: one per hardware thread), at most one
/// per kWorkPerThread items, at least one.
inline unsigned thread_count(int threads, std::size_t count) {
  const unsigned wanted = threads > 0 ? static_cast<unsigned>(threads) : std::max(1u, std::thread::hardware_concurrency());
  return static_cast<unsigned>(std::min<std::size_t>(wanted, std::max<std::size_t>(1, count / kWorkPerThread)));
}

/// Runs body(failed) on `n_threads` threads, this one included; `failed` turns true once any of
/// them threw, so that the others stop taking work. Every thread is joined before the first
/// exception is rethrown here.
template <class Body>
void run_on_threads(unsigned n_threads, const Body& body) {
  std::atomic<bool> failed{false};
  std::vector<std::exception_ptr> errors(n_threads);
  auto work = [&](unsigned t) {
    try {
      body(failed);
    } catch (...) {
      errors[t] = std::current_exception();
      failed = true;
    }
  };
  std::vector<std::thread> workers;
  for (unsigned t = 1; t < n_threads; ++t) workers.emplace_back(work, t);
  work(0);
  for (auto& w : workers) w.join();
  for (const auto& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace rtsceres::detail
