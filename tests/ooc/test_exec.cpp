#include "ooc/exec.h"

#include <gtest/gtest.h>

#include <atomic>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>

#include "core/error.h"

namespace meshpipe {
namespace {

constexpr uint64_t kMiB = uint64_t(1) << 20;

TEST(Exec, ThreadsFollowTheWorkShareOfTheBudget) {
  MemoryBudget b(100 * kMiB);  // 50 MiB of work share
  EXPECT_EQ(threads_for(b, 0, 1000), max_threads());
  EXPECT_EQ(threads_for(b, 60 * kMiB, 1000), 1);  // always one at least
  EXPECT_EQ(threads_for(b, 25 * kMiB, 1000), std::min(2, max_threads()));
  EXPECT_EQ(threads_for(b, kMiB, 1), 1);  // never more than the tasks
  MemoryBudget::Lease l = b.lease("other", 40 * kMiB);
  EXPECT_EQ(threads_for(b, 6 * kMiB, 1000), 1);
}

TEST(Exec, ARunLeasesItsThreadsWorkingSetsAndGivesThemBack) {
  MemoryBudget b(100 * kMiB);
  uint64_t share = 0;
  b.set_elastic([&](uint64_t s) { share = s; });
  std::mutex mu;
  std::set<uint64_t> leased;
  std::set<std::thread::id> ids;
  std::atomic<int> running{0}, most{0};
  ParallelOptions o;
  o.task_bytes = 20 * kMiB;  // two fit the work share
  run_parallel(
      &b, "test", 64,
      [&](uint32_t) {
        const int r = ++running;
        int m = most;
        while (r > m && !most.compare_exchange_weak(m, r)) {
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
        std::lock_guard<std::mutex> l(mu);
        for (const auto& [name, bytes] : b.leases())
          if (name == "test") leased.insert(bytes);
        ids.insert(std::this_thread::get_id());
        --running;
      },
      o);
  const uint64_t threads = uint64_t(std::min(2, max_threads()));
  EXPECT_EQ(leased, std::set<uint64_t>{threads * 20 * kMiB});
  EXPECT_LE(most.load(), int(threads));
  EXPECT_TRUE(b.leases().empty());
  EXPECT_EQ(share, 60 * kMiB);
}

TEST(Exec, ProgressCancelsAndTheFirstErrorIsRethrown) {
  MemoryBudget b(100 * kMiB);
  std::atomic<int> ran{0};
  ParallelOptions o;
  o.progress = [&](double f) { return f < 0.25; };
  EXPECT_THROW(run_parallel(
                   &b, "cancel", 1000, [&](uint32_t) { ++ran; }, o),
               Cancelled);
  EXPECT_LT(ran.load(), 1000);
  EXPECT_THROW(run_parallel(&b, "fail", 100,
                            [&](uint32_t i) {
                              if (i == 17) throw std::runtime_error("chunk 17");
                            },
                            {}),
               std::runtime_error);
  EXPECT_TRUE(b.leases().empty());
  int n = 0;
  run_parallel(nullptr, "none", 0, [&](uint32_t) { ++n; });
  EXPECT_EQ(n, 0);
}

TEST(Exec, ThreadLimitCapsEveryRun) {
  MemoryBudget b(100 * kMiB);
  {
    ThreadLimit one(1);
    EXPECT_EQ(max_threads(), 1);
    EXPECT_EQ(threads_for(b, 0, 100), 1);
  }
  EXPECT_EQ(max_threads(), int(std::max(1u, std::thread::hardware_concurrency())));
}

}  // namespace
}  // namespace meshpipe
