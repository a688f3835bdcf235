// ChunkCache: LRU eviction within the budget, hits, pins, write-back of dirty chunks, threads
// pinning concurrently, BudgetError, memory size parsing.
#include "ooc/chunk_cache.h"

#include <gtest/gtest.h>
#include <tbb/parallel_for.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "core/error.h"
#include "ooc/store/store.h"

namespace meshpipe {
namespace {

namespace fs = std::filesystem;

constexpr uint32_t kChunks = 20;
constexpr int kGrid = 8;  // quads per side of each chunk's grid

/// Chunk `id`: a kGrid x kGrid grid of quads at x offset id * kGrid, global ids distinct per
/// chunk, no seams.
Chunk make_chunk(uint32_t id) {
  Chunk c(id);
  std::vector<Vertex> v;
  for (int y = 0; y <= kGrid; ++y) {
    for (int x = 0; x <= kGrid; ++x) {
      v.push_back(c.mesh.add_vertex(Vec3(double(id) * kGrid + x, y, 0.25 * id)));
    }
  }
  auto at = [&](int x, int y) { return v[size_t(y) * (kGrid + 1) + size_t(x)]; };
  for (int y = 0; y < kGrid; ++y) {
    for (int x = 0; x < kGrid; ++x)
      c.mesh.add_quad(at(x, y), at(x + 1, y), at(x + 1, y + 1), at(x, y + 1));
  }
  for (size_t i = 0; i < c.mesh.vertices_size(); ++i) {
    c.global_ids.push_back(uint64_t(id) * 1000 + i);
  }
  return c;
}

/// Fails the test and aborts if `fn` does not return within `seconds` (a deadlock would
/// otherwise hang the whole test program).
void within(int seconds, const std::function<void()>& fn) {
  std::mutex m;
  std::condition_variable cv;
  bool done = false;
  std::exception_ptr error;
  std::thread t([&] {
    try {
      fn();
    } catch (...) {
      error = std::current_exception();
    }
    std::lock_guard<std::mutex> lk(m);
    done = true;
    cv.notify_all();
  });
  {
    std::unique_lock<std::mutex> lk(m);
    if (!cv.wait_for(lk, std::chrono::seconds(seconds), [&] { return done; })) {
      std::cerr << "ChunkCache test did not finish within " << seconds << " s (deadlock?)\n";
      std::abort();
    }
  }
  t.join();
  if (error) std::rethrow_exception(error);
}

class ChunkCacheTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "meshpipe_cache_XXXXXX").string();
    ASSERT_NE(mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
    path_ = (fs::path(dir_) / "test.mps").string();
    Store s = Store::create(path_);
    for (uint32_t i = 0; i < kChunks; ++i) s.write_chunk(make_chunk(i));
    s.commit();
    store_ = std::make_unique<Store>(Store::open(path_));
    // The decoded size of the chunks (all grids are alike, take the largest).
    ChunkCache big(*store_, uint64_t(1) << 30);
    for (uint32_t i = 0; i < kChunks; ++i) {
      chunk_bytes_ = std::max<uint64_t>(chunk_bytes_, big.pin(i)->memory_bytes());
    }
    ASSERT_GT(chunk_bytes_, 0u);
  }
  void TearDown() override {
    store_.reset();
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  /// A budget that holds `n` chunks but not n + 1.
  uint64_t budget_for(int n) const { return n * chunk_bytes_ + chunk_bytes_ / 2; }

  std::string dir_, path_;
  std::unique_ptr<Store> store_;
  uint64_t chunk_bytes_ = 0;
};

TEST_F(ChunkCacheTest, SequentialPinsEvictWithinTheBudget) {
  const uint64_t budget = budget_for(3);
  ChunkCache cache(*store_, budget);
  EXPECT_EQ(cache.budget(), budget);
  EXPECT_EQ(&cache.store(), store_.get());
  for (uint32_t i = 0; i < kChunks; ++i) {
    {
      ChunkCache::Pin p = cache.pin(i);
      ASSERT_TRUE(p);
      EXPECT_EQ(p->id, i);
      EXPECT_EQ(p.chunk().mesh.n_faces(), size_t(kGrid * kGrid));
      EXPECT_EQ((*p).global_ids[0], uint64_t(i) * 1000);
    }
    EXPECT_LE(cache.stats().resident_bytes, budget) << "after chunk " << i;
  }
  CacheStats s = cache.stats();
  EXPECT_EQ(s.misses, kChunks);
  EXPECT_EQ(s.hits, 0u);
  EXPECT_EQ(s.evictions, kChunks - 3);
  EXPECT_EQ(s.writebacks, 0u);
  EXPECT_EQ(s.bytes_written, 0u);
  EXPECT_LE(s.peak_resident_bytes, budget);
  EXPECT_GE(s.peak_resident_bytes, 3 * chunk_bytes_ * 9 / 10);
  EXPECT_EQ(s.budget_bytes, budget);
  EXPECT_EQ(s.over_budget_pins, 0u);
  uint64_t file_bytes = 0;
  for (const ChunkInfo& c : store_->manifest().chunks) file_bytes += c.file_bytes;
  EXPECT_EQ(s.bytes_read, file_bytes);

  // The last three are resident (hits), the first one is not.
  cache.pin(19);
  cache.pin(18);
  cache.pin(17);
  EXPECT_EQ(cache.stats().hits, 3u);
  cache.pin(0);
  EXPECT_EQ(cache.stats().misses, kChunks + 1);
}

TEST_F(ChunkCacheTest, EvictsTheLeastRecentlyUsed) {
  ChunkCache cache(*store_, budget_for(3));
  cache.pin(0);
  cache.pin(1);
  cache.pin(2);
  cache.pin(0);  // hit: 1 is now the least recently used
  cache.pin(3);  // evicts 1
  EXPECT_EQ(cache.stats().evictions, 1u);
  const uint64_t misses = cache.stats().misses;
  cache.pin(0);
  cache.pin(2);
  cache.pin(3);
  EXPECT_EQ(cache.stats().misses, misses);  // all three resident
  cache.pin(1);
  EXPECT_EQ(cache.stats().misses, misses + 1);
}

TEST_F(ChunkCacheTest, RepeatedPinsAreHitsAndShareOneCopy) {
  ChunkCache cache(*store_, budget_for(3));
  for (int k = 0; k < 10; ++k) cache.pin(5);
  EXPECT_EQ(cache.stats().misses, 1u);
  EXPECT_EQ(cache.stats().hits, 9u);
  ChunkCache::Pin a = cache.pin(5), b = cache.pin(5);
  EXPECT_EQ(&*a, &*b);
  EXPECT_EQ(cache.stats().resident_bytes, a->memory_bytes());
}

TEST_F(ChunkCacheTest, PinnedChunkIsNeverEvicted) {
  const uint64_t budget = budget_for(3);
  ChunkCache cache(*store_, budget);
  ChunkCache::Pin held = cache.pin(0);
  const Chunk* address = &*held;
  for (uint32_t i = 1; i < kChunks; ++i) {
    cache.pin(i);
    EXPECT_LE(cache.stats().resident_bytes, budget);
  }
  EXPECT_EQ(cache.stats().evictions, kChunks - 3);
  EXPECT_EQ(&*held, address);
  EXPECT_EQ(held->id, 0u);
  EXPECT_EQ(held->mesh.position(held->mesh.vertex_handle(1)), Vec3(1, 0, 0));
  const uint64_t hits = cache.stats().hits;
  ChunkCache::Pin again = cache.pin(0);
  EXPECT_EQ(cache.stats().hits, hits + 1);
  EXPECT_EQ(&*again, address);
}

TEST_F(ChunkCacheTest, PinsMoveAndRelease) {
  ChunkCache cache(*store_, budget_for(2));
  ChunkCache::Pin empty;
  EXPECT_FALSE(empty);
  EXPECT_THROW(empty.mutable_chunk(), InvalidArgument);
  empty.update_size();  // no-op

  ChunkCache::Pin a = cache.pin(0);
  const Chunk* address = &*a;
  ChunkCache::Pin b(std::move(a));
  EXPECT_FALSE(a);  // NOLINT(bugprone-use-after-move): a moved-from pin is empty
  ASSERT_TRUE(b);
  EXPECT_EQ(&*b, address);
  std::vector<ChunkCache::Pin> pins;
  pins.push_back(std::move(b));
  // Still pinned through the vector: chunks 1..4 evict each other, never chunk 0.
  for (uint32_t i = 1; i <= 4; ++i) cache.pin(i);
  EXPECT_EQ(cache.stats().evictions, 3u);
  ChunkCache::Pin c;
  c = std::move(pins[0]);
  pins.clear();
  EXPECT_EQ(&*c, address);
  EXPECT_EQ(cache.stats().hits, 0u);
  c = cache.pin(5);  // pins 5 (evicting 4), then releases 0
  EXPECT_EQ(c->id, 5u);
  EXPECT_EQ(cache.stats().evictions, 4u);
  cache.pin(6);  // evicts 0, the only unpinned chunk
  EXPECT_EQ(cache.stats().evictions, 5u);
  const uint64_t misses = cache.stats().misses;
  c = ChunkCache::Pin();
  EXPECT_FALSE(c);
  cache.pin(0);
  EXPECT_EQ(cache.stats().misses, misses + 1);
}

TEST_F(ChunkCacheTest, DirtyChunkIsWrittenBackBeforeEviction) {
  const Vec3 moved(100, 200, 300);
  {
    ChunkCache cache(*store_, budget_for(3));
    {
      ChunkCache::Pin p = cache.pin(7);
      Chunk& c = p.mutable_chunk();
      c.mesh.position(c.mesh.vertex_handle(4)) = moved;
    }
    for (uint32_t i = 10; i < 15; ++i) cache.pin(i);  // evicts 7
    CacheStats s = cache.stats();
    EXPECT_EQ(s.writebacks, 1u);
    EXPECT_GT(s.bytes_written, 0u);
    EXPECT_EQ(s.bytes_written, store_->staged().chunks[7].file_bytes);
    EXPECT_GE(s.evictions, 3u);
    // Read back from the store (a miss): the modification is there.
    const uint64_t misses = s.misses;
    ChunkCache::Pin p = cache.pin(7);
    EXPECT_EQ(cache.stats().misses, misses + 1);
    EXPECT_EQ(p->mesh.position(p->mesh.vertex_handle(4)), moved);
    cache.flush();  // nothing dirty: no further write
    EXPECT_EQ(cache.stats().writebacks, 1u);
  }
  store_->commit();
  Store reopened = Store::open(path_);
  Chunk c = reopened.read_chunk(7);
  EXPECT_EQ(c.mesh.position(c.mesh.vertex_handle(4)), moved);
  Chunk other = reopened.read_chunk(8);
  EXPECT_EQ(other.mesh.position(other.mesh.vertex_handle(4)), Vec3(8 * kGrid + 4, 0, 2));
}

TEST_F(ChunkCacheTest, FlushWritesPinnedDirtyChunksAndDestructorWritesTheRest) {
  {
    ChunkCache cache(*store_, budget_for(4));
    ChunkCache::Pin p = cache.pin(3);
    p.mutable_chunk().mesh.position(p->mesh.vertex_handle(0)) = Vec3(-1, -2, -3);
    cache.flush();
    EXPECT_EQ(cache.stats().writebacks, 1u);
    cache.flush();  // clean now
    EXPECT_EQ(cache.stats().writebacks, 1u);
    EXPECT_EQ(p->mesh.position(p->mesh.vertex_handle(0)), Vec3(-1, -2, -3));

    // Modified again after the flush, and another chunk unpinned and dirty at destruction.
    p.mutable_chunk().mesh.position(p->mesh.vertex_handle(1)) = Vec3(-4, -5, -6);
    ChunkCache::Pin q = cache.pin(9);
    q.mutable_chunk().mesh.position(q->mesh.vertex_handle(0)) = Vec3(9, 9, 9);
  }
  store_->commit();
  Store reopened = Store::open(path_);
  Chunk c3 = reopened.read_chunk(3);
  EXPECT_EQ(c3.mesh.position(c3.mesh.vertex_handle(0)), Vec3(-1, -2, -3));
  EXPECT_EQ(c3.mesh.position(c3.mesh.vertex_handle(1)), Vec3(-4, -5, -6));
  Chunk c9 = reopened.read_chunk(9);
  EXPECT_EQ(c9.mesh.position(c9.mesh.vertex_handle(0)), Vec3(9, 9, 9));
}

TEST_F(ChunkCacheTest, ALowerBudgetEvictsDownToItAndWritesDirtyChunksBack) {
  const Vec3 moved(7, 8, 9);
  ChunkCache cache(*store_, budget_for(6));
  {
    ChunkCache::Pin p = cache.pin(0);  // the least recently used, and dirty
    p.mutable_chunk().mesh.position(p->mesh.vertex_handle(1)) = moved;
  }
  for (uint32_t i = 1; i < 6; ++i) cache.pin(i);
  ChunkCache::Pin held = cache.pin(5);  // pinned: stays whatever the budget
  EXPECT_EQ(cache.stats().evictions, 0u);
  cache.set_budget(budget_for(2));
  CacheStats s = cache.stats();
  EXPECT_EQ(cache.budget(), budget_for(2));
  EXPECT_EQ(s.budget_bytes, budget_for(2));
  EXPECT_LE(s.resident_bytes, budget_for(2));
  EXPECT_EQ(s.writebacks, 1u);  // chunk 0, before it was dropped
  EXPECT_EQ(s.evictions, 4u);   // 0-3; 4 and the pinned 5 fit
  EXPECT_EQ(held->id, 5u);
  // pins from now on are held to the lower budget; the written-back change reads back
  for (uint32_t i = 6; i < 12; ++i) {
    cache.pin(i);
    EXPECT_LE(cache.stats().resident_bytes, budget_for(2)) << "after chunk " << i;
  }
  EXPECT_EQ(cache.pin(0)->mesh.position(cache.pin(0)->mesh.vertex_handle(1)), moved);
  // a higher one evicts nothing and lets more stay
  const uint64_t evictions = cache.stats().evictions;
  cache.set_budget(budget_for(8));
  EXPECT_EQ(cache.stats().evictions, evictions);
  for (uint32_t i = 12; i < 18; ++i) cache.pin(i);
  EXPECT_GT(cache.stats().resident_bytes, budget_for(5));
  EXPECT_LE(cache.stats().resident_bytes, budget_for(8));
}

TEST_F(ChunkCacheTest, PropertyChangeSurvivesEviction) {
  {
    ChunkCache cache(*store_, budget_for(2));
    {
      ChunkCache::Pin p = cache.pin(2);
      Chunk& c = p.mutable_chunk();
      auto q = c.mesh.add_vertex_property<float>("quality", 0.5f);
      q[c.mesh.vertex_handle(3)] = 7.25f;
    }
    for (uint32_t i = 4; i < 8; ++i) cache.pin(i);
    EXPECT_EQ(cache.stats().writebacks, 1u);
    ChunkCache::Pin p = cache.pin(2);
    ASSERT_TRUE(p->mesh.has_vertex_property<float>("quality"));
    auto q = p->mesh.get_vertex_property<float>("quality");
    EXPECT_EQ(q[p->mesh.vertex_handle(3)], 7.25f);
    EXPECT_EQ(q[p->mesh.vertex_handle(2)], 0.5f);
  }
  store_->commit();
  Chunk c = Store::open(path_).read_chunk(2);
  auto q = c.mesh.get_vertex_property<float>("quality");
  ASSERT_TRUE(q);
  EXPECT_EQ(q[c.mesh.vertex_handle(3)], 7.25f);
}

TEST_F(ChunkCacheTest, ClearDropsUnpinnedChunks) {
  ChunkCache cache(*store_, budget_for(5));
  ChunkCache::Pin held = cache.pin(0);
  {
    ChunkCache::Pin p = cache.pin(1);
    p.mutable_chunk().mesh.position(p->mesh.vertex_handle(0)) = Vec3(5, 5, 5);
  }
  cache.pin(2);
  cache.clear();
  CacheStats s = cache.stats();
  EXPECT_EQ(s.writebacks, 1u);
  EXPECT_EQ(s.resident_bytes, held->memory_bytes());
  cache.pin(1);
  cache.pin(0);
  EXPECT_EQ(cache.stats().misses, 4u);  // 0, 1, 2, then 1 again
  EXPECT_EQ(cache.stats().hits, 1u);
}

TEST_F(ChunkCacheTest, UpdateSizeFollowsGrowth) {
  const uint64_t budget = budget_for(3);
  ChunkCache cache(*store_, budget);
  cache.pin(0);
  cache.pin(1);
  ChunkCache::Pin p = cache.pin(2);
  EXPECT_EQ(cache.stats().evictions, 0u);
  Chunk& c = p.mutable_chunk();
  const size_t n = c.mesh.vertices_size();
  // Grow to about two chunks: the other two no longer fit beside it.
  while (c.memory_bytes() < 2 * chunk_bytes_) {
    c.mesh.vertex_property_container().reserve(c.mesh.vertex_property_container().size() + n);
    c.mesh.add_vertex(Vec3(0, 0, 0));
    c.global_ids.push_back(local_global_id(2, uint32_t(c.global_ids.size())));
  }
  p.update_size();
  CacheStats s = cache.stats();
  EXPECT_LE(s.resident_bytes, budget);
  EXPECT_GE(s.evictions, 1u);
  EXPECT_GE(s.resident_bytes, c.memory_bytes());

  // Grown past the whole budget while pinned: everything else goes, the pin stays.
  while (c.memory_bytes() <= budget) {
    c.mesh.vertex_property_container().reserve(c.mesh.vertex_property_container().size() + n);
    c.mesh.add_vertex(Vec3(0, 0, 0));
    c.global_ids.push_back(local_global_id(2, uint32_t(c.global_ids.size())));
  }
  p.update_size();
  s = cache.stats();
  EXPECT_EQ(s.evictions, 2u);
  EXPECT_EQ(s.resident_bytes, c.memory_bytes());
  // The growth happened before the cache could evict: the peak shows it honestly.
  EXPECT_GE(s.peak_resident_bytes, c.memory_bytes());
}

TEST_F(ChunkCacheTest, ThisThreadPinningMoreThanFitsIsBudgetError) {
  const uint64_t budget = budget_for(3);
  ChunkCache cache(*store_, budget);
  ChunkCache::Pin a = cache.pin(0), b = cache.pin(1), c = cache.pin(2);
  try {
    cache.pin(3);
    FAIL() << "expected BudgetError";
  } catch (const BudgetError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(std::to_string(budget) + " bytes"), std::string::npos) << msg;
    EXPECT_NE(msg.find("chunk 3"), std::string::npos) << msg;
    // The chunk size it gives is the one the chunk has (all grids are alike).
    const size_t at = msg.find("needs ");
    ASSERT_NE(at, std::string::npos) << msg;
    EXPECT_NEAR(double(std::stoull(msg.substr(at + 6))), double(chunk_bytes_),
                0.05 * double(chunk_bytes_))
        << msg;
  }
  // Nothing leaked: the failed pin holds no memory, and works once a pin is released.
  EXPECT_EQ(cache.stats().resident_bytes,
            a->memory_bytes() + b->memory_bytes() + c->memory_bytes());
  b = ChunkCache::Pin();
  ChunkCache::Pin d = cache.pin(3);
  EXPECT_EQ(d->id, 3u);
  EXPECT_LE(cache.stats().peak_resident_bytes, budget);
}

TEST_F(ChunkCacheTest, WaitsForAnotherThreadToUnpin) {
  const uint64_t budget = budget_for(3);
  ChunkCache cache(*store_, budget);
  within(60, [&] {
    std::vector<ChunkCache::Pin> pins;
    for (uint32_t i = 0; i < 3; ++i) pins.push_back(cache.pin(i));
    std::atomic<bool> released{false}, got{false};
    std::thread other([&] {
      ChunkCache::Pin p = cache.pin(3);  // the budget is full of pins of the main thread
      EXPECT_TRUE(released.load());
      EXPECT_EQ(p->id, 3u);
      got = true;
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    EXPECT_FALSE(got.load());
    released = true;
    pins.erase(pins.begin() + 1);  // unpin chunk 1
    other.join();
    EXPECT_TRUE(got.load());
  });
  EXPECT_LE(cache.stats().peak_resident_bytes, budget);
  EXPECT_EQ(cache.stats().evictions, 1u);
}

TEST_F(ChunkCacheTest, ThreadsWaitingForEachOtherGetBudgetErrorNotAHang) {
  ChunkCache cache(*store_, budget_for(3));
  within(60, [&] {
    std::mutex m;
    std::condition_variable cv;
    int ready = 0;
    std::atomic<int> errors{0}, successes{0};
    auto worker = [&](std::vector<uint32_t> first, uint32_t then) {
      std::vector<ChunkCache::Pin> pins;
      for (uint32_t id : first) pins.push_back(cache.pin(id));
      {
        std::unique_lock<std::mutex> lk(m);
        ++ready;
        cv.notify_all();
        cv.wait(lk, [&] { return ready == 2; });
      }
      try {
        pins.push_back(cache.pin(then));  // fits this thread's pins, not both threads'
        ++successes;
      } catch (const BudgetError& e) {
        EXPECT_NE(std::string(e.what()).find("waiting"), std::string::npos) << e.what();
        ++errors;
      }
    };
    std::thread a(worker, std::vector<uint32_t>{0, 1}, 5);
    std::thread b(worker, std::vector<uint32_t>{2}, 6);
    a.join();
    b.join();
    EXPECT_EQ(errors.load(), 1);
    EXPECT_EQ(successes.load(), 1);
  });
}

TEST_F(ChunkCacheTest, ConcurrentRandomPins) {
  const uint64_t budget = budget_for(4);
  ChunkCache cache(*store_, budget);
  constexpr int kThreads = 2, kPins = 1000;
  std::mutex chunk_mutex[kChunks];  // the test's own lock for modifying a chunk
  std::atomic<int> bumps[kChunks];
  for (auto& b : bumps) b = 0;
  std::atomic<uint64_t> pins_made{0}, max_resident{0};
  std::atomic<bool> wrong{false};

  within(120, [&] {
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t) {
      threads.emplace_back([&, t] {
        std::mt19937 rng(1234 + t);
        std::uniform_int_distribution<uint32_t> pick(0, kChunks - 1);
        for (int k = 0; k < kPins; ++k) {
          const uint32_t id = pick(rng);
          ChunkCache::Pin p = cache.pin(id);
          ++pins_made;
          if (p->id != id || p->global_ids[1] != uint64_t(id) * 1000 + 1) wrong = true;
          if (k % 4 == 0) {  // sometimes a second pin while holding the first
            const uint32_t id2 = pick(rng);
            ChunkCache::Pin p2 = cache.pin(id2);
            ++pins_made;
            if (p2->id != id2) wrong = true;
          }
          if (k % 3 == 0) {  // sometimes modify: counts in vertex 0's z
            std::lock_guard<std::mutex> lk(chunk_mutex[id]);
            Chunk& c = p.mutable_chunk();
            c.mesh.position(c.mesh.vertex_handle(0)).z() += 1;
            ++bumps[id];
          }
          uint64_t r = cache.stats().resident_bytes, m = max_resident.load();
          while (r > m && !max_resident.compare_exchange_weak(m, r)) {
          }
        }
      });
    }
    for (auto& th : threads) th.join();
  });
  EXPECT_FALSE(wrong.load());
  CacheStats s = cache.stats();
  EXPECT_EQ(s.hits + s.misses, pins_made.load());
  EXPECT_LE(max_resident.load(), budget);
  EXPECT_LE(s.peak_resident_bytes, budget);
  EXPECT_LE(s.resident_bytes, budget);
  EXPECT_GT(s.evictions, 0u);
  EXPECT_GE(s.misses, uint64_t(kChunks));
  EXPECT_GT(s.writebacks, 0u);

  // No modification lost: every chunk's vertex 0 moved up once per bump.
  cache.flush();
  store_->commit();
  Store reopened = Store::open(path_);
  for (uint32_t i = 0; i < kChunks; ++i) {
    Chunk c = reopened.read_chunk(i);
    EXPECT_EQ(c.mesh.position(c.mesh.vertex_handle(0)).z(), 0.25 * i + bumps[i].load())
        << "chunk " << i;
  }
}

TEST_F(ChunkCacheTest, AChunkIsLoadedOnceWhenThreadsPinItTogether) {
  ChunkCache cache(*store_, budget_for(kChunks));
  constexpr int kThreads = 4;
  within(60, [&] {
    std::atomic<int> ready{0};
    std::vector<std::thread> threads;
    std::vector<const Chunk*> seen(kThreads * kChunks);
    for (int t = 0; t < kThreads; ++t) {
      threads.emplace_back([&, t] {
        ++ready;
        while (ready.load() < kThreads) std::this_thread::yield();
        for (uint32_t i = 0; i < kChunks; ++i) seen[t * kChunks + i] = &*cache.pin(i);
      });
    }
    for (auto& th : threads) th.join();
    for (int t = 1; t < kThreads; ++t) {
      for (uint32_t i = 0; i < kChunks; ++i) EXPECT_EQ(seen[t * kChunks + i], seen[i]);
    }
  });
  CacheStats s = cache.stats();
  EXPECT_EQ(s.misses, kChunks);
  EXPECT_EQ(s.hits, (kThreads - 1) * kChunks);
  EXPECT_EQ(s.evictions, 0u);
  EXPECT_EQ(s.resident_bytes, kChunks * chunk_bytes_);  // one copy of each
}

TEST_F(ChunkCacheTest, TbbParallelForPins) {
  const uint64_t budget = budget_for(4);
  ChunkCache cache(*store_, budget);
  std::atomic<uint64_t> pins_made{0};
  std::atomic<bool> wrong{false};
  within(120, [&] {
    tbb::parallel_for(0, 1000, [&](int k) {
      const uint32_t id = uint32_t((k * 7919u) % kChunks);
      ChunkCache::Pin p = cache.pin(id);
      ++pins_made;
      if (p->id != id || cache.stats().resident_bytes > budget) wrong = true;
    });
  });
  EXPECT_FALSE(wrong.load());
  CacheStats s = cache.stats();
  EXPECT_EQ(s.hits + s.misses, pins_made.load());
  EXPECT_LE(s.peak_resident_bytes, budget);
}

TEST_F(ChunkCacheTest, ChunkLargerThanTheBudgetIsAllowedAlone) {
  const uint64_t budget = chunk_bytes_ / 2;
  ChunkCache cache(*store_, budget);
  {
    ChunkCache::Pin p = cache.pin(0);
    EXPECT_EQ(p->id, 0u);
    EXPECT_EQ(cache.stats().over_budget_pins, 1u);
    EXPECT_GT(cache.stats().resident_bytes, budget);
    try {
      cache.pin(1);  // this thread already holds the whole budget
      FAIL() << "expected BudgetError";
    } catch (const BudgetError& e) {
      EXPECT_NE(std::string(e.what()).find(std::to_string(budget)), std::string::npos);
    }
  }
  ChunkCache::Pin q = cache.pin(1);  // evicts chunk 0 first
  CacheStats s = cache.stats();
  EXPECT_EQ(s.over_budget_pins, 2u);
  EXPECT_EQ(s.evictions, 1u);
  EXPECT_EQ(s.resident_bytes, q->memory_bytes());
}

TEST_F(ChunkCacheTest, UnknownChunkIdIsInvalidArgument) {
  ChunkCache cache(*store_, budget_for(3));
  try {
    cache.pin(kChunks);
    FAIL() << "expected InvalidArgument";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("chunk 20"), std::string::npos) << e.what();
  }
  EXPECT_THROW(cache.pin(999999), InvalidArgument);
  CacheStats s = cache.stats();
  EXPECT_EQ(s.hits + s.misses, 0u);
  EXPECT_EQ(s.resident_bytes, 0u);
}

TEST_F(ChunkCacheTest, CorruptChunkFileIsCorruptErrorAndLeavesTheCacheUsable) {
  const fs::path file = fs::path(path_) / store_->staged().chunks[4].file;
  {
    std::fstream f(file, std::ios::in | std::ios::out | std::ios::binary);
    ASSERT_TRUE(f);
    f.seekg(40);
    char byte = 0;
    f.read(&byte, 1);
    byte = char(byte ^ 0x5a);
    f.seekp(40);
    f.write(&byte, 1);
  }
  ChunkCache cache(*store_, budget_for(3));
  EXPECT_THROW(cache.pin(4), CorruptError);
  EXPECT_THROW(cache.pin(4), CorruptError);  // not left half-loaded: tried again
  EXPECT_EQ(cache.stats().resident_bytes, 0u);
  EXPECT_EQ(cache.pin(5)->id, 5u);
}

TEST(MemorySize, Parses) {
  EXPECT_EQ(parse_memory_size("1G"), uint64_t(1) << 30);
  EXPECT_EQ(parse_memory_size("512M"), uint64_t(512) << 20);
  EXPECT_EQ(parse_memory_size("64k"), uint64_t(64) << 10);
  EXPECT_EQ(parse_memory_size("64K"), uint64_t(64) << 10);
  EXPECT_EQ(parse_memory_size("1.5G"), uint64_t(3) << 29);
  EXPECT_EQ(parse_memory_size("100MiB"), uint64_t(100) << 20);
  EXPECT_EQ(parse_memory_size("2gb"), uint64_t(2) << 30);
  EXPECT_EQ(parse_memory_size("1000000"), 1000000u);
  EXPECT_EQ(parse_memory_size("123B"), 123u);
  EXPECT_EQ(parse_memory_size(" 8 KiB "), 8192u);
  EXPECT_EQ(parse_memory_size("0.5k"), 512u);
  EXPECT_EQ(parse_memory_size(".5M"), uint64_t(1) << 19);
  EXPECT_EQ(parse_memory_size("2T"), uint64_t(2) << 40);
  EXPECT_EQ(parse_memory_size("0"), 0u);
  EXPECT_EQ(parse_memory_size("18446744073709551615"), UINT64_MAX);
}

TEST(MemorySize, RejectsWhatIsNotASize) {
  for (const char* text : {"", "   ", "abc", "12X", "-1", "1.2.3", "G", "1e9", "0x10", "1 G B",
                           "5Mi", "99999999999999999999", "20000000000G", "."}) {
    try {
      parse_memory_size(text);
      ADD_FAILURE() << "accepted '" << text << "'";
    } catch (const InvalidArgument& e) {
      EXPECT_NE(std::string(e.what()).find("'" + std::string(text) + "'"), std::string::npos)
          << e.what();
    }
  }
}

TEST(MemorySize, DefaultBudget) {
  const char* old = std::getenv("MESHPIPE_MEMORY_BUDGET");
  const std::string saved = old ? old : "";
  setenv("MESHPIPE_MEMORY_BUDGET", "256M", 1);
  EXPECT_EQ(default_memory_budget(), uint64_t(256) << 20);
  setenv("MESHPIPE_MEMORY_BUDGET", "lots", 1);
  try {
    default_memory_budget();
    ADD_FAILURE() << "accepted 'lots'";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("MESHPIPE_MEMORY_BUDGET"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("lots"), std::string::npos);
  }
  unsetenv("MESHPIPE_MEMORY_BUDGET");
  const uint64_t def = default_memory_budget();
  EXPECT_GE(def, uint64_t(64) << 20);
  // Half of MemAvailable (it moves a little between the two reads).
  std::ifstream in("/proc/meminfo");
  std::string key;
  uint64_t kb = 0;
  while (in >> key) {
    if (key == "MemAvailable:" && in >> kb) break;
    in.ignore(1 << 10, '\n');
  }
  if (kb > 0 && kb * 512 > (uint64_t(64) << 20)) {
    EXPECT_NEAR(double(def), double(kb * 512), double(kb * 512) * 0.2);
  }
  if (old) setenv("MESHPIPE_MEMORY_BUDGET", saved.c_str(), 1);
}

}  // namespace
}  // namespace meshpipe
