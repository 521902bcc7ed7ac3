#pragma once
// A tiny static-partition parallel loop on std::thread. Not OpenMP on purpose: PyTorch wheels
// bundle their own libgomp, and two OpenMP runtimes in one process misbehave.
//
// The thread count never changes a result: every kernel splits its work so that each output
// depends on its own index alone, or sums in a fixed order.
#include <algorithm>
#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <exception>
#include <string>
#include <thread>
#include <vector>

#if defined(__linux__)
#include <sched.h>
#endif

#include "common/validate.hpp"

namespace rmis {

// The most threads RMIS_NUM_THREADS may ask for: a typo such as 10000000 must not spawn that many.
constexpr unsigned kMaxThreads = 1024;

// The value of RMIS_NUM_THREADS (`value`, null when unset): 0 when unset or empty (no override),
// else a positive integer <= kMaxThreads. Anything else throws std::invalid_argument naming the
// variable, from the call that would have used it: a wrong setting is reported, never ignored.
inline unsigned parse_num_threads(const char* value) {
  if (value == nullptr || *value == '\0') return 0;
  unsigned long n = 0;
  const char* c = value;
  for (; *c >= '0' && *c <= '9' && n <= kMaxThreads; ++c)
    n = 10 * n + static_cast<unsigned>(*c - '0');
  if (*c != '\0' || n < 1 || n > kMaxThreads)
    invalid("RMIS_NUM_THREADS", "must be an integer from 1 to " + format_number(kMaxThreads) +
                                    ", got '" + value + "'");
  return static_cast<unsigned>(n);
}

// The CPUs this process may run on: sched_getaffinity's set, which container CPU limits
// (docker --cpuset-cpus, taskset, Kubernetes static CPU manager) shrink, unlike
// hardware_concurrency(); hardware_concurrency() where the affinity cannot be read.
inline unsigned available_cpus() {
#if defined(__linux__)
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof set, &set) == 0) {
    const int n = CPU_COUNT(&set);
    if (n > 0) return static_cast<unsigned>(n);
  }
#endif
  const unsigned n = std::thread::hardware_concurrency();
  return n == 0 ? 1u : n;
}

// What `threads = 0` means: RMIS_NUM_THREADS when set, else every CPU available to the process.
// Read on each call (a getenv and a system call, negligible beside a kernel) so that a change of
// the variable takes effect at once.
inline unsigned hardware_threads() {
  const unsigned n = parse_num_threads(std::getenv("RMIS_NUM_THREADS"));
  return n != 0 ? n : available_cpus();
}

// Calls body(begin, end) on disjoint chunks covering [0, n). Chunks are contiguous so results
// are the same whatever the thread count. Runs inline when the work is too small to pay.
template <class Body>
void parallel_for(std::size_t n, Body&& body, std::size_t min_per_thread = 1,
                  unsigned threads = 0) {
  if (threads == 0) threads = hardware_threads();
  const std::size_t max_useful = std::max<std::size_t>(1, n / std::max<std::size_t>(1, min_per_thread));
  const std::size_t t = std::min<std::size_t>(threads, max_useful);
  if (t <= 1) {
    body(std::size_t{0}, n);
    return;
  }
  std::vector<std::thread> pool;
  std::vector<std::exception_ptr> errors(t);
  pool.reserve(t - 1);
  const std::size_t chunk = (n + t - 1) / t;
  for (std::size_t k = 1; k < t; ++k) {
    const std::size_t b = std::min(n, k * chunk), e = std::min(n, b + chunk);
    pool.emplace_back([&, k, b, e] {
      try {
        body(b, e);
      } catch (...) {
        errors[k] = std::current_exception();
      }
    });
  }
  try {
    body(std::size_t{0}, std::min(n, chunk));
  } catch (...) {
    errors[0] = std::current_exception();
  }
  for (auto& th : pool) th.join();
  for (auto& err : errors)
    if (err) std::rethrow_exception(err);
}

// Like parallel_for, but threads pull chunks of `chunk` indices from a shared counter: for work
// whose cost varies, or on a loaded machine where a statically assigned half would wait for a
// descheduled thread. Each index must depend on nothing but itself, so the answer is the same
// whatever the schedule.
template <class Body>
void parallel_for_dynamic(std::size_t n, Body&& body, std::size_t chunk = 1,
                          unsigned threads = 0) {
  chunk = std::max<std::size_t>(1, chunk);
  const std::size_t chunks = (n + chunk - 1) / chunk;
  if (threads == 0) threads = hardware_threads();
  std::atomic<std::size_t> next{0};
  parallel_for(
      std::min<std::size_t>(chunks, threads),
      [&](std::size_t, std::size_t) {
        for (std::size_t c; (c = next.fetch_add(1, std::memory_order_relaxed)) < chunks;)
          body(c * chunk, std::min(n, (c + 1) * chunk));
      },
      1, threads);
}

}  // namespace rmis
