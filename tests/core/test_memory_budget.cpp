#include "core/memory_budget.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

#include "core/error.h"

namespace meshpipe {
namespace {

constexpr uint64_t kMiB = uint64_t(1) << 20;

TEST(MemoryBudget, WorkLeasesShareHalfTheTotalAndTheCacheTakesTheRest) {
  MemoryBudget b(100 * kMiB);
  std::vector<uint64_t> told;
  b.set_elastic([&](uint64_t s) { told.push_back(s); });
  ASSERT_EQ(told.size(), 1u);
  EXPECT_EQ(told[0], 60 * kMiB);  // the ceiling share while nothing is leased
  EXPECT_EQ(b.work_available(), 50 * kMiB);
  {
    MemoryBudget::Lease l = b.lease("threads", 30 * kMiB);
    EXPECT_EQ(l.bytes(), 30 * kMiB);
    EXPECT_EQ(b.work_available(), 20 * kMiB);
    EXPECT_EQ(b.elastic_share(), 60 * kMiB);  // 100 - 30 = 70, above the ceiling
    MemoryBudget::Lease m = b.lease("bvh", 20 * kMiB);
    EXPECT_EQ(b.elastic_share(), 50 * kMiB);  // 100 - 50
    EXPECT_EQ(told.back(), 50 * kMiB);
    EXPECT_THROW(b.lease("more", 1), BudgetError);
    const auto ls = b.leases();
    ASSERT_EQ(ls.size(), 2u);
    EXPECT_EQ(ls[0].first, "threads");
    EXPECT_EQ(ls[1].second, 20 * kMiB);
  }
  EXPECT_TRUE(b.leases().empty());
  EXPECT_EQ(told.back(), 60 * kMiB);
  EXPECT_EQ(b.peak_work(), 50 * kMiB);
}

TEST(MemoryBudget, LeaseUpToShrinksToWhatIsLeftButGrantsTheMinimum) {
  MemoryBudget b(100 * kMiB);
  MemoryBudget::Lease a = b.lease_up_to("a", 80 * kMiB);
  EXPECT_EQ(a.bytes(), 50 * kMiB);
  MemoryBudget::Lease c = b.lease_up_to("c", 10 * kMiB, 10 * kMiB);  // one task's least
  EXPECT_EQ(c.bytes(), 10 * kMiB);
  EXPECT_EQ(b.elastic_share(), 40 * kMiB);  // 100 - 60
  MemoryBudget::Lease d = b.lease_up_to("d", 10 * kMiB);
  EXPECT_EQ(d.bytes(), 0u);
  MemoryBudget::Lease e = b.lease_up_to("e", 30 * kMiB, 30 * kMiB);  // beyond the work share
  EXPECT_EQ(b.elastic_share(), 25 * kMiB);                           // the floor holds
  e.release();
  a.release();
  a.release();  // idempotent
  EXPECT_EQ(b.work_available(), 40 * kMiB);
  MemoryBudget::Lease moved = std::move(c);
  EXPECT_EQ(b.work_available(), 40 * kMiB);
  moved = MemoryBudget::Lease();
  EXPECT_EQ(b.work_available(), 50 * kMiB);
}

TEST(MemoryBudget, CapsLowerTheTotalWhileTheyLiveAndNest) {
  MemoryBudget b(100 * kMiB);
  uint64_t share = 0;
  b.set_elastic([&](uint64_t s) { share = s; });
  {
    MemoryBudget::Cap half = b.cap(50 * kMiB);
    EXPECT_EQ(b.total(), 50 * kMiB);
    EXPECT_EQ(share, 30 * kMiB);
    {
      MemoryBudget::Cap more = b.cap(80 * kMiB);  // the lowest wins
      EXPECT_EQ(b.total(), 50 * kMiB);
      MemoryBudget::Cap less = b.cap(20 * kMiB);
      EXPECT_EQ(b.total(), 20 * kMiB);
      EXPECT_EQ(b.work_available(), 10 * kMiB);
    }
    EXPECT_EQ(b.total(), 50 * kMiB);
  }
  EXPECT_EQ(b.total(), 100 * kMiB);
  EXPECT_EQ(share, 60 * kMiB);
  b.clear_elastic();
  MemoryBudget::Lease l = b.lease("x", kMiB);
  EXPECT_EQ(share, 60 * kMiB);  // no callback once cleared
}

TEST(MemoryBudget, TheLastShareToldIsTheCurrentOneUnderConcurrentLeases) {
  MemoryBudget b(1000 * kMiB);
  std::atomic<uint64_t> last{0};
  b.set_elastic([&](uint64_t s) { last = s; });
  std::vector<std::thread> ts;
  for (int t = 0; t < 4; ++t)
    ts.emplace_back([&, t] {
      for (int i = 0; i < 2000; ++i) {
        MemoryBudget::Lease l = b.lease_up_to("t", uint64_t(1 + (i + t) % 7) * kMiB);
      }
    });
  for (auto& t : ts) t.join();
  EXPECT_TRUE(b.leases().empty());
  EXPECT_EQ(last.load(), b.elastic_share());
  EXPECT_EQ(last.load(), 600 * kMiB);
}

TEST(MemoryBudget, ParsesSizesAndNamesTheBadOnes) {
  EXPECT_EQ(parse_memory_size("64M"), 64 * kMiB);
  EXPECT_EQ(parse_memory_size("1.5 GiB"), 1536 * kMiB);
  EXPECT_EQ(parse_memory_size("4096"), 4096u);
  try {
    parse_memory_size("12 parsecs");
    FAIL();
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("12 parsecs"), std::string::npos);
  }
}

}  // namespace
}  // namespace meshpipe
