#include "common/parallel.hpp"

#include <gtest/gtest.h>

#include <cstdlib>
#include <numeric>
#include <stdexcept>
#include <string>
#include <vector>

#include "expect_invalid.hpp"

#if defined(__linux__)
#include <sched.h>
#endif

namespace {

using rmis::hardware_threads;
using rmis::parse_num_threads;
using rmis::test::expect_throws_naming;

// Sets RMIS_NUM_THREADS for one scope and puts the previous value back.
class ScopedNumThreads {
 public:
  explicit ScopedNumThreads(const char* value) {
    if (const char* old = std::getenv("RMIS_NUM_THREADS")) old_ = old, had_ = true;
    if (value)
      setenv("RMIS_NUM_THREADS", value, 1);
    else
      unsetenv("RMIS_NUM_THREADS");
  }
  ~ScopedNumThreads() {
    if (had_)
      setenv("RMIS_NUM_THREADS", old_.c_str(), 1);
    else
      unsetenv("RMIS_NUM_THREADS");
  }

 private:
  std::string old_;
  bool had_ = false;
};

TEST(NumThreads, ParsesPositiveIntegersAndTreatsUnsetAsNoOverride) {
  EXPECT_EQ(parse_num_threads(nullptr), 0u);
  EXPECT_EQ(parse_num_threads(""), 0u);
  EXPECT_EQ(parse_num_threads("1"), 1u);
  EXPECT_EQ(parse_num_threads("12"), 12u);
  EXPECT_EQ(parse_num_threads("1024"), 1024u);
}

TEST(NumThreads, RejectsAnythingElseNamingTheVariable) {
  for (const char* bad : {"0", "-2", "abc", "4x", " 4", "2.5", "1025", "99999999999999999999"})
    expect_throws_naming([&] { parse_num_threads(bad); }, "RMIS_NUM_THREADS: ");
}

TEST(NumThreads, TheVariableOverridesTheCpuCount) {
  {
    const ScopedNumThreads env("3");
    EXPECT_EQ(hardware_threads(), 3u);
  }
  {
    const ScopedNumThreads env(nullptr);
    EXPECT_EQ(hardware_threads(), rmis::available_cpus());
  }
  {
    // An invalid value fails the call that would use it rather than being ignored.
    const ScopedNumThreads env("zero");
    expect_throws_naming([] { hardware_threads(); }, "RMIS_NUM_THREADS: ");
    expect_throws_naming([] { rmis::parallel_for(10, [](std::size_t, std::size_t) {}); },
                         "RMIS_NUM_THREADS: ");
    // An explicit thread count does not consult it.
    int calls = 0;
    rmis::parallel_for(10, [&](std::size_t b, std::size_t e) { calls += int(e - b); }, 1, 1);
    EXPECT_EQ(calls, 10);
  }
}

TEST(NumThreads, AvailableCpusFollowsTheAffinityMask) {
#if defined(__linux__)
  cpu_set_t set;
  CPU_ZERO(&set);
  ASSERT_EQ(sched_getaffinity(0, sizeof set, &set), 0);
  EXPECT_EQ(rmis::available_cpus(), static_cast<unsigned>(CPU_COUNT(&set)));
  // Pinned to one CPU (as a container limit would), the count follows.
  int first = 0;
  while (!CPU_ISSET(first, &set)) ++first;
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(first, &one);
  ASSERT_EQ(sched_setaffinity(0, sizeof one, &one), 0);
  const unsigned pinned = rmis::available_cpus();
  ASSERT_EQ(sched_setaffinity(0, sizeof set, &set), 0);
  EXPECT_EQ(pinned, 1u);
#else
  EXPECT_GE(rmis::available_cpus(), 1u);
#endif
}

TEST(ParallelFor, CoversEveryIndexOnceForAnyThreadCount) {
  for (unsigned threads : {1u, 2u, 3u, 7u, 64u})
    for (std::size_t n : {0u, 1u, 5u, 1000u}) {
      std::vector<int> hits(n, 0);
      rmis::parallel_for(
          n, [&](std::size_t b, std::size_t e) {
            for (std::size_t i = b; i < e; ++i) ++hits[i];
          },
          1, threads);
      EXPECT_EQ(std::accumulate(hits.begin(), hits.end(), 0), static_cast<int>(n));
      for (int h : hits) EXPECT_EQ(h, 1);
      std::vector<int> dyn(n, 0);
      rmis::parallel_for_dynamic(
          n, [&](std::size_t b, std::size_t e) {
            for (std::size_t i = b; i < e; ++i) ++dyn[i];
          },
          3, threads);
      for (int h : dyn) EXPECT_EQ(h, 1);
    }
}

TEST(ParallelFor, RethrowsAWorkersException) {
  EXPECT_THROW(rmis::parallel_for(
                   100,
                   [](std::size_t b, std::size_t) {
                     if (b > 0) throw std::runtime_error("worker");
                   },
                   1, 4),
               std::runtime_error);
}

}  // namespace
