// Chunked bitsets and typed selections: exact small cases, Boolean identities on random
// selections over many chunks of random sizes (checked bit by bit against a plain reference
// model), the compact representation, iteration order, masks, serialization and its errors.
#include <gtest/gtest.h>

#include <tbb/parallel_for.h>

#include <algorithm>
#include <random>
#include <string>
#include <vector>

#include "core/selection.h"

using namespace meshpipe;

namespace meshpipe {
// Readable failure output: the count and the state of each chunk.
void PrintTo(const ChunkedBitset& b, std::ostream* os) {
  *os << "ChunkedBitset(" << b.n_chunks() << " chunks, " << b.count() << " set:";
  for (uint32_t c = 0; c < b.n_chunks() && c < 16; ++c)
    *os << " " << b.count(c) << "/" << b.chunk_size(c);
  *os << (b.n_chunks() > 16 ? " ...)" : ")");
}
}  // namespace meshpipe

namespace {

/// The reference model: one vector<bool> per chunk.
using Model = std::vector<std::vector<bool>>;

Model model_of(const ChunkedBitset& b) {
  Model m(b.n_chunks());
  for (uint32_t c = 0; c < b.n_chunks(); ++c) {
    m[c].resize(b.chunk_size(c));
    for (uint64_t i = 0; i < b.chunk_size(c); ++i) m[c][i] = b.test(c, i);
  }
  return m;
}

uint64_t model_count(const Model& m) {
  uint64_t n = 0;
  for (const auto& chunk : m) n += uint64_t(std::count(chunk.begin(), chunk.end(), true));
  return n;
}

/// Bits, per-chunk counts, states and invariants of `b` all agree with `m`.
void expect_matches(const ChunkedBitset& b, const Model& m) {
  ASSERT_EQ(b.check_invariants(), "");
  ASSERT_EQ(b.n_chunks(), m.size());
  uint64_t total = 0;
  for (uint32_t c = 0; c < m.size(); ++c) {
    ASSERT_EQ(b.chunk_size(c), m[c].size());
    uint64_t n = uint64_t(std::count(m[c].begin(), m[c].end(), true));
    total += n;
    ASSERT_EQ(b.count(c), n) << "chunk " << c;
    ChunkState expected = n == 0             ? ChunkState::AllClear
                          : n == m[c].size() ? ChunkState::AllSet
                                             : ChunkState::Dense;
    ASSERT_EQ(b.state(c), expected) << "chunk " << c;
    for (uint64_t i = 0; i < m[c].size(); ++i)
      ASSERT_EQ(b.test(c, i), bool(m[c][i])) << "chunk " << c << " index " << i;
  }
  ASSERT_EQ(b.count(), total);
}

/// A random layout of `n` chunks: empty, tiny, word-boundary and odd sizes mixed.
std::vector<uint64_t> random_layout(std::mt19937_64& rng, size_t n) {
  static const uint64_t special[] = {0, 1, 2, 63, 64, 65, 127, 128, 129, 1000};
  std::vector<uint64_t> sizes(n);
  for (auto& s : sizes) {
    if (rng() % 2)
      s = special[rng() % (sizeof(special) / sizeof(special[0]))];
    else
      s = rng() % 5000;
  }
  return sizes;
}

/// A random bitset over `sizes`: each chunk empty, full, sparse, half, nearly full, a range, or
/// built from a mask; written through different entry points.
ChunkedBitset random_bitset(std::mt19937_64& rng, const std::vector<uint64_t>& sizes) {
  ChunkedBitset b(sizes);
  for (uint32_t c = 0; c < sizes.size(); ++c) {
    const uint64_t n = sizes[c];
    if (n == 0) continue;
    switch (rng() % 7) {
      case 0:
        break;  // all clear
      case 1:
        b.set_all(c, true);
        break;
      case 2:  // sparse, bit by bit
        for (uint64_t k = 0; k < 1 + n / 50; ++k) b.set(c, rng() % n);
        break;
      case 3: {  // about half, from a mask
        std::vector<uint8_t> mask(n);
        for (auto& x : mask) x = uint8_t(rng() % 2);
        b.from_mask(c, mask.data(), n);
        break;
      }
      case 4:  // nearly full: clear a few bits of a full chunk
        b.set_all(c, true);
        for (uint64_t k = 0; k < 1 + n / 100; ++k) b.set(c, rng() % n, false);
        break;
      case 5: {  // a range
        uint64_t x = rng() % (n + 1), y = rng() % (n + 1);
        b.set_range(c, std::min(x, y), std::max(x, y), true);
        break;
      }
      default: {  // overlapping ranges set and cleared
        for (int k = 0; k < 4; ++k) {
          uint64_t x = rng() % (n + 1), y = rng() % (n + 1);
          b.set_range(c, std::min(x, y), std::max(x, y), k % 2 == 0);
        }
        break;
      }
    }
  }
  return b;
}

ChunkedBitset inverted(ChunkedBitset b) {
  b.invert();
  return b;
}
ChunkedBitset operator|(ChunkedBitset a, const ChunkedBitset& b) {
  a.combine(b);
  return a;
}
ChunkedBitset operator&(ChunkedBitset a, const ChunkedBitset& b) {
  a.intersect(b);
  return a;
}
ChunkedBitset operator-(ChunkedBitset a, const ChunkedBitset& b) {
  a.subtract(b);
  return a;
}

Model model_op(const Model& a, const Model& b, int op) {
  Model r = a;
  for (size_t c = 0; c < a.size(); ++c)
    for (size_t i = 0; i < a[c].size(); ++i) {
      bool x = a[c][i], y = b[c][i];
      r[c][i] = op == 0 ? (x || y) : op == 1 ? (x && y) : (x && !y);
    }
  return r;
}

std::vector<uint64_t> collect_iter(const ChunkedBitset& b, uint32_t c) {
  std::vector<uint64_t> out;
  for (uint64_t i : b.set_indices(c)) out.push_back(i);
  return out;
}
std::vector<uint64_t> collect_callback(const ChunkedBitset& b, uint32_t c) {
  std::vector<uint64_t> out;
  b.for_each_set(c, [&](uint64_t i) { out.push_back(i); });
  return out;
}
std::vector<uint64_t> collect_model(const Model& m, uint32_t c) {
  std::vector<uint64_t> out;
  for (uint64_t i = 0; i < m[c].size(); ++i)
    if (m[c][i]) out.push_back(i);
  return out;
}

template <class Fn>
void expect_format_error(Fn&& fn, const std::string& needle) {
  try {
    fn();
    ADD_FAILURE() << "no FormatError (expected one mentioning '" << needle << "')";
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

}  // namespace

// ==================================================================== exact small cases

TEST(ChunkedBitset, StartsAllClear) {
  ChunkedBitset b({10, 0, 64, 65, 130});
  EXPECT_EQ(b.n_chunks(), 5u);
  EXPECT_EQ(b.chunk_size(3), 65u);
  EXPECT_EQ(b.size(), 269u);
  EXPECT_EQ(b.count(), 0u);
  EXPECT_TRUE(b.none());
  EXPECT_FALSE(b.all());
  for (uint32_t c = 0; c < 5; ++c) EXPECT_EQ(b.state(c), ChunkState::AllClear);
  EXPECT_EQ(b.check_invariants(), "");

  ChunkedBitset empty;
  EXPECT_EQ(empty.n_chunks(), 0u);
  EXPECT_EQ(empty.count(), 0u);
  EXPECT_TRUE(empty.none());
  EXPECT_TRUE(empty.all());
}

TEST(ChunkedBitset, SetTestCount) {
  ChunkedBitset b({10, 0, 64, 65, 130});
  b.set(0, 3);
  b.set(0, 9);
  b.set(2, 63);
  b.set(3, 64);
  b.set(4, 0);
  b.set(4, 64);
  b.set(4, 129);
  b.set(4, 129);  // twice: no change
  EXPECT_TRUE(b.test(0, 3));
  EXPECT_TRUE(b.test(0, 9));
  EXPECT_FALSE(b.test(0, 4));
  EXPECT_TRUE(b.test(2, 63));
  EXPECT_FALSE(b.test(2, 62));
  EXPECT_TRUE(b.test(3, 64));
  EXPECT_FALSE(b.test(3, 63));
  EXPECT_TRUE(b.test(4, 129));
  EXPECT_EQ(b.count(0), 2u);
  EXPECT_EQ(b.count(1), 0u);
  EXPECT_EQ(b.count(2), 1u);
  EXPECT_EQ(b.count(3), 1u);
  EXPECT_EQ(b.count(4), 3u);
  EXPECT_EQ(b.count(), 7u);
  EXPECT_EQ(b.state(0), ChunkState::Dense);
  EXPECT_EQ(b.state(1), ChunkState::AllClear);

  b.set(4, 64, false);
  b.set(4, 65, false);  // already clear
  EXPECT_FALSE(b.test(4, 64));
  EXPECT_EQ(b.count(4), 2u);
  b.set(0, 3, false);
  b.set(0, 9, false);
  EXPECT_EQ(b.state(0), ChunkState::AllClear);
  EXPECT_EQ(b.count(), 4u);
  EXPECT_EQ(b.check_invariants(), "");
}

TEST(ChunkedBitset, OutOfRangeThrows) {
  ChunkedBitset b({10, 0});
  EXPECT_THROW(b.test(2, 0), InvalidArgument);
  EXPECT_THROW(b.test(0, 10), InvalidArgument);
  EXPECT_THROW(b.test(1, 0), InvalidArgument);
  EXPECT_THROW(b.set(0, 10), InvalidArgument);
  EXPECT_THROW(b.set(5, 0), InvalidArgument);
  EXPECT_THROW(b.set_range(0, 5, 11, true), InvalidArgument);
  EXPECT_THROW(b.set_range(0, 6, 5, true), InvalidArgument);
  EXPECT_THROW(b.set_all(2, true), InvalidArgument);
  EXPECT_THROW(b.count(2), InvalidArgument);
  EXPECT_THROW(b.chunk_size(2), InvalidArgument);
  EXPECT_THROW(b.state(2), InvalidArgument);
  EXPECT_THROW(b.set_indices(2), InvalidArgument);
  EXPECT_THROW(b.to_mask(2), InvalidArgument);
  EXPECT_THROW(ChunkedBitset({ChunkedBitset::kMaxChunkSize + 1}), InvalidArgument);
  try {
    b.set(0, 12);
    ADD_FAILURE() << "set(0, 12) did not throw";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("index 12"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("10 elements"), std::string::npos) << e.what();
  }
  EXPECT_EQ(b.count(), 0u);
}

TEST(ChunkedBitset, SetRangeExact) {
  const std::vector<uint64_t> sizes = {200};
  struct Op {
    uint64_t begin, end;
    bool value;
  };
  const std::vector<Op> ops = {{3, 5, true},    {60, 70, true}, {0, 64, true},    {64, 128, true},
                               {10, 11, false}, {5, 5, false},  {128, 200, true}, {0, 200, false},
                               {1, 199, true},  {0, 1, true},   {199, 200, true}, {63, 65, false}};
  ChunkedBitset b(sizes);
  Model m = model_of(b);
  for (const Op& op : ops) {
    b.set_range(0, op.begin, op.end, op.value);
    for (uint64_t i = op.begin; i < op.end; ++i) m[0][i] = op.value;
    expect_matches(b, m);
  }
  EXPECT_EQ(b.count(), 198u);
}

TEST(ChunkedBitset, EmptyChunksStayAllClear) {
  ChunkedBitset b({0, 0, 3});
  b.set_all(0, true);
  EXPECT_EQ(b.state(0), ChunkState::AllClear);
  b.set_range(1, 0, 0, true);
  b.invert();
  EXPECT_EQ(b.state(0), ChunkState::AllClear);
  EXPECT_EQ(b.state(1), ChunkState::AllClear);
  EXPECT_EQ(b.state(2), ChunkState::AllSet);
  EXPECT_TRUE(b.all());
  EXPECT_EQ(b.count(), 3u);
  std::vector<uint8_t> none;
  b.from_mask(0, none.data(), 0);
  EXPECT_EQ(b.state(0), ChunkState::AllClear);
  EXPECT_EQ(collect_iter(b, 0), std::vector<uint64_t>{});
  EXPECT_EQ(b.check_invariants(), "");
}

// ==================================================================== compact representation

TEST(ChunkedBitset, BitByBitBecomesAllSetThenAllClear) {
  for (uint64_t n : {1u, 63u, 64u, 65u, 1000u}) {
    ChunkedBitset b({n, 7});
    for (uint64_t i = 0; i < n; ++i) {
      EXPECT_EQ(b.state(0), i == 0 ? ChunkState::AllClear : ChunkState::Dense);
      b.set(0, i);
    }
    EXPECT_EQ(b.state(0), ChunkState::AllSet) << n;
    EXPECT_EQ(b.count(0), n);
    EXPECT_EQ(b.check_invariants(), "");
    const size_t all_set_bytes = b.memory_bytes();
    for (uint64_t i = n; i-- > 0;) {
      b.set(0, i, false);
      EXPECT_EQ(b.state(0), i == 0 ? ChunkState::AllClear : ChunkState::Dense);
    }
    EXPECT_EQ(b.count(), 0u);
    EXPECT_EQ(b.check_invariants(), "");
    EXPECT_EQ(b.memory_bytes(), all_set_bytes);  // no words left behind
  }
}

TEST(ChunkedBitset, RangesAndOpsCollapse) {
  ChunkedBitset b({100, 100});
  b.set_range(0, 0, 50, true);
  b.set_range(0, 50, 100, true);
  EXPECT_EQ(b.state(0), ChunkState::AllSet);
  b.set_range(0, 0, 60, false);
  b.set_range(0, 60, 100, false);
  EXPECT_EQ(b.state(0), ChunkState::AllClear);

  // Two complementary halves combine to AllSet, intersect to AllClear.
  ChunkedBitset lo({100, 100}), hi({100, 100});
  lo.set_range(0, 0, 37, true);
  hi.set_range(0, 37, 100, true);
  EXPECT_EQ((lo | hi).state(0), ChunkState::AllSet);
  EXPECT_EQ((lo & hi).state(0), ChunkState::AllClear);
  EXPECT_EQ((lo - lo).state(0), ChunkState::AllClear);
  ChunkedBitset full({100, 100});
  full.fill(true);
  EXPECT_EQ(full - lo, inverted(lo));
  EXPECT_EQ((full - lo).count(), 63u + 100u);
  EXPECT_EQ((lo - full).count(), 0u);
  EXPECT_EQ((full & lo), lo);
  ChunkedBitset hi_and_chunk1 = hi;
  hi_and_chunk1.set_all(1, true);
  EXPECT_EQ(inverted(lo), hi_and_chunk1);
}

TEST(ChunkedBitset, AllSetHugeChunksAreSmall) {
  const size_t n_chunks = 1000;
  const uint64_t per_chunk = 200000;
  ChunkedBitset b(std::vector<uint64_t>(n_chunks, per_chunk));
  const size_t clear_bytes = b.memory_bytes();
  b.fill(true);
  EXPECT_EQ(b.count(), n_chunks * per_chunk);
  EXPECT_TRUE(b.all());
  EXPECT_LT(b.memory_bytes(), size_t(64 * 1024)) << b.memory_bytes();
  EXPECT_EQ(b.memory_bytes(), clear_bytes);

  // One bit changed materializes exactly one chunk (25 000 bytes of words), and undoing it
  // frees them again.
  b.set(500, 12345, false);
  EXPECT_EQ(b.count(), n_chunks * per_chunk - 1);
  EXPECT_EQ(b.memory_bytes(), clear_bytes + per_chunk / 8);
  b.set(500, 12345, true);
  EXPECT_EQ(b.memory_bytes(), clear_bytes);

  b.invert();
  EXPECT_TRUE(b.none());
  EXPECT_LT(b.memory_bytes(), size_t(64 * 1024));
  ChunkedBitset c = b;
  c.invert();
  b.combine(c);
  EXPECT_TRUE(b.all());
  EXPECT_LT(b.memory_bytes(), size_t(64 * 1024));
  // The serialized form of an all-set selection is as small: 16 + 9 bytes per chunk.
  EXPECT_EQ(b.serialize().size(), 16 + 9 * n_chunks);
}

// ==================================================================== iteration

TEST(ChunkedBitset, IterationAscending) {
  ChunkedBitset b({130, 70, 0, 5, 64});
  const std::vector<uint64_t> picks = {129, 0, 64, 63, 65, 127, 1};
  for (uint64_t i : picks) b.set(0, i);
  b.set_all(1, true);
  b.set(4, 63);
  const std::vector<uint64_t> expected0 = {0, 1, 63, 64, 65, 127, 129};
  EXPECT_EQ(collect_iter(b, 0), expected0);
  EXPECT_EQ(collect_callback(b, 0), expected0);
  std::vector<uint64_t> expected1(70);
  for (uint64_t i = 0; i < 70; ++i) expected1[i] = i;
  EXPECT_EQ(collect_iter(b, 1), expected1);
  EXPECT_EQ(collect_callback(b, 1), expected1);
  EXPECT_TRUE(collect_iter(b, 2).empty());
  EXPECT_TRUE(collect_iter(b, 3).empty());
  EXPECT_TRUE(collect_callback(b, 3).empty());
  EXPECT_EQ(collect_iter(b, 4), std::vector<uint64_t>{63});
  // A dense chunk whose first words are zero.
  ChunkedBitset z({1000});
  z.set(0, 999);
  z.set(0, 700);
  EXPECT_EQ(collect_iter(z, 0), (std::vector<uint64_t>{700, 999}));
  // Post-increment and std algorithms work on the range.
  auto r = z.set_indices(0);
  auto it = r.begin();
  EXPECT_EQ(*it++, 700u);
  EXPECT_EQ(*it, 999u);
  EXPECT_EQ(std::distance(r.begin(), r.end()), 2);
}

// ==================================================================== random Boolean identities

TEST(ChunkedBitset, RandomOpsMatchReference) {
  std::mt19937_64 rng(12345);
  for (int round = 0; round < 8; ++round) {
    const auto sizes = random_layout(rng, 30 + rng() % 50);
    ChunkedBitset a = random_bitset(rng, sizes), b = random_bitset(rng, sizes);
    const Model ma = model_of(a), mb = model_of(b);
    expect_matches(a, ma);
    expect_matches(b, mb);
    expect_matches(a | b, model_op(ma, mb, 0));
    expect_matches(a & b, model_op(ma, mb, 1));
    expect_matches(a - b, model_op(ma, mb, 2));
    expect_matches(b - a, model_op(mb, ma, 2));
    Model mna = ma;
    for (auto& chunk : mna) chunk.flip();
    expect_matches(inverted(a), mna);
    EXPECT_EQ(a.count_intersection(b), model_count(model_op(ma, mb, 1)));
    // Iteration and masks agree with the model in every chunk.
    for (uint32_t c = 0; c < sizes.size(); ++c) {
      ASSERT_EQ(collect_iter(a, c), collect_model(ma, c));
      ASSERT_EQ(collect_callback(a, c), collect_model(ma, c));
      std::vector<uint8_t> mask = a.to_mask(c);
      ASSERT_EQ(mask.size(), sizes[c]);
      for (uint64_t i = 0; i < sizes[c]; ++i) ASSERT_EQ(mask[i], ma[c][i] ? 1 : 0);
    }
  }
}

TEST(ChunkedBitset, RandomBooleanIdentities) {
  std::mt19937_64 rng(777);
  for (int round = 0; round < 30; ++round) {
    const auto sizes = random_layout(rng, 1 + rng() % 120);
    const ChunkedBitset a = random_bitset(rng, sizes), b = random_bitset(rng, sizes);
    SCOPED_TRACE("round " + std::to_string(round));
    // De Morgan.
    EXPECT_EQ(inverted(a | b), inverted(a) & inverted(b));
    EXPECT_EQ(inverted(a & b), inverted(a) | inverted(b));
    // Involution.
    EXPECT_EQ(inverted(inverted(a)), a);
    // Difference.
    EXPECT_EQ(a - b, a & inverted(b));
    // Inclusion-exclusion.
    EXPECT_EQ((a | b).count() + (a & b).count(), a.count() + b.count());
    EXPECT_EQ(a.count_intersection(b), (a & b).count());
    // Complement counts, commutativity, absorption, self operations.
    EXPECT_EQ(inverted(a).count(), a.size() - a.count());
    EXPECT_EQ(a | b, b | a);
    EXPECT_EQ(a & b, b & a);
    EXPECT_EQ(a | (a & b), a);
    EXPECT_EQ(a & (a | b), a);
    EXPECT_EQ((a - b) | (a & b), a);
    EXPECT_TRUE(((a - b) & b).none());
    ChunkedBitset s = a;
    s.combine(s);
    EXPECT_EQ(s, a);
    s.intersect(s);
    EXPECT_EQ(s, a);
    s.subtract(s);
    EXPECT_TRUE(s.none());
    for (const ChunkedBitset* x : {&a, &b}) EXPECT_EQ(x->check_invariants(), "");
    EXPECT_EQ((a | b).check_invariants(), "");
    EXPECT_EQ((a & b).check_invariants(), "");
    EXPECT_EQ((a - b).check_invariants(), "");
    EXPECT_EQ(inverted(a).check_invariants(), "");
  }
}

TEST(ChunkedBitset, BigChunkParallelKernels) {
  // 5M elements in one chunk: the word kernels split across threads.
  const uint64_t n = 5000000 + 13;
  std::mt19937_64 rng(99);
  std::vector<uint8_t> ma(n), mb(n);
  for (uint64_t i = 0; i < n; ++i) {
    uint64_t r = rng();
    ma[i] = uint8_t(r & 1);
    mb[i] = uint8_t((r >> 1) % 3 == 0);
  }
  ChunkedBitset a({n}), b({n});
  a.from_mask(0, ma.data(), n);
  b.from_mask(0, mb.data(), n);
  uint64_t na = 0, nb = 0, n_or = 0, n_and = 0, n_andnot = 0;
  for (uint64_t i = 0; i < n; ++i) {
    na += ma[i];
    nb += mb[i];
    n_or += ma[i] | mb[i];
    n_and += ma[i] & mb[i];
    n_andnot += ma[i] & !mb[i];
  }
  EXPECT_EQ(a.count(), na);
  EXPECT_EQ(b.count(), nb);
  EXPECT_EQ((a | b).count(), n_or);
  EXPECT_EQ((a & b).count(), n_and);
  EXPECT_EQ((a - b).count(), n_andnot);
  EXPECT_EQ(a.count_intersection(b), n_and);
  EXPECT_EQ(inverted(a).count(), n - na);
  ChunkedBitset full({n});
  full.fill(true);
  EXPECT_EQ((full - b).count(), n - nb);
  EXPECT_EQ((a - b).check_invariants(), "");
  EXPECT_EQ(a.to_mask(0), ma);
}

TEST(ChunkedBitset, LayoutMismatchThrows) {
  ChunkedBitset a({10, 20}), fewer({10}), other_size({10, 21});
  EXPECT_THROW(a.combine(fewer), InvalidArgument);
  EXPECT_THROW(a.intersect(other_size), InvalidArgument);
  EXPECT_THROW(a.subtract(other_size), InvalidArgument);
  EXPECT_THROW(a.count_intersection(fewer), InvalidArgument);
  try {
    a.combine(other_size);
    ADD_FAILURE();
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("chunk 1 has 20 vs 21"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(a == other_size);
}

TEST(ChunkedBitset, ConcurrentWritesToDifferentChunks) {
  const std::vector<uint64_t> sizes(64, 3000);
  ChunkedBitset b(sizes);
  tbb::parallel_for(size_t(0), sizes.size(), [&](size_t c) {
    for (uint64_t i = c % 3; i < sizes[c]; i += 3) b.set(uint32_t(c), i);
  });
  EXPECT_EQ(b.count(), 64u * 1000);
  EXPECT_EQ(b.check_invariants(), "");
}

// ==================================================================== masks

TEST(ChunkedBitset, Masks) {
  ChunkedBitset b({5, 3, 70});
  const uint8_t mask[] = {0, 7, 0, 255, 1};  // any nonzero byte is set
  b.from_mask(0, mask, 5);
  EXPECT_EQ(b.to_mask(0), (std::vector<uint8_t>{0, 1, 0, 1, 1}));
  EXPECT_EQ(b.count(0), 3u);
  const uint8_t ones[] = {1, 1, 1};
  b.from_mask(1, ones, 3);
  EXPECT_EQ(b.state(1), ChunkState::AllSet);
  std::vector<uint8_t> zeros(70, 0);
  b.from_mask(2, zeros.data(), 70);
  EXPECT_EQ(b.state(2), ChunkState::AllClear);
  EXPECT_EQ(b.to_mask(2), zeros);
  EXPECT_THROW(b.from_mask(1, ones, 2), InvalidArgument);
  std::vector<uint8_t> out(3, 9);
  b.to_mask(1, out.data());
  EXPECT_EQ(out, (std::vector<uint8_t>{1, 1, 1}));
  EXPECT_EQ(b.check_invariants(), "");

  // Long masks with arbitrary nonzero bytes (every byte value, at every position in a word).
  std::mt19937_64 rng(3);
  for (uint64_t n : {64u, 1000u, 4097u}) {
    std::vector<uint8_t> m(n);
    for (auto& x : m) x = (rng() % 2) ? uint8_t(rng() % 256) : 0;
    ChunkedBitset l({n});
    l.from_mask(0, m.data(), n);
    uint64_t set = 0;
    for (uint64_t i = 0; i < n; ++i) {
      ASSERT_EQ(l.test(0, i), m[i] != 0) << i;
      set += m[i] != 0;
    }
    EXPECT_EQ(l.count(), set);
    std::vector<uint8_t> back = l.to_mask(0);
    for (uint64_t i = 0; i < n; ++i) ASSERT_EQ(back[i], m[i] != 0 ? 1 : 0) << i;
  }
}

// ==================================================================== serialization

TEST(ChunkedBitset, SerializeExactBytes) {
  ChunkedBitset b({3, 0, 70});
  b.set_all(0, true);
  b.set(2, 0);
  b.set(2, 69);
  const std::vector<uint8_t> bytes = b.serialize();
  std::vector<uint8_t> expected = {'M', 'P', 'B', 'S', 1, 0, 0, 0, 3, 0, 0, 0, 0, 0, 0, 0};
  auto u64 = [&](uint64_t v) {
    for (int i = 0; i < 8; ++i) expected.push_back(uint8_t(v >> (8 * i)));
  };
  u64(3);
  expected.push_back(1);  // AllSet
  u64(0);
  expected.push_back(0);  // AllClear
  u64(70);
  expected.push_back(2);  // Dense, two words
  u64(1);
  u64(uint64_t(1) << 5);
  EXPECT_EQ(bytes, expected);
  EXPECT_EQ(ChunkedBitset::parse(bytes), b);
}

TEST(ChunkedBitset, SerializeRoundTrip) {
  std::mt19937_64 rng(4242);
  for (int round = 0; round < 20; ++round) {
    const auto sizes = random_layout(rng, rng() % 100);
    const ChunkedBitset a = random_bitset(rng, sizes);
    const ChunkedBitset back = ChunkedBitset::parse(a.serialize(), "round trip");
    EXPECT_EQ(back, a);
    EXPECT_EQ(back.check_invariants(), "");
    EXPECT_EQ(back.count(), a.count());
  }
  const ChunkedBitset none;
  EXPECT_EQ(ChunkedBitset::parse(none.serialize()), none);
}

TEST(ChunkedBitset, ParseNormalizesUniformDenseChunks) {
  // Two dense chunks of 3 elements, one with every bit set and one with none: not what
  // serialize() writes, but valid; they come back uniform.
  std::vector<uint8_t> bytes = {'M', 'P', 'B', 'S', 1, 0, 0, 0};
  auto u64 = [&](uint64_t v) {
    for (int i = 0; i < 8; ++i) bytes.push_back(uint8_t(v >> (8 * i)));
  };
  u64(2);
  u64(3);
  bytes.push_back(2);
  u64(7);
  u64(3);
  bytes.push_back(2);
  u64(0);
  ChunkedBitset b = ChunkedBitset::parse(bytes);
  EXPECT_EQ(b.state(0), ChunkState::AllSet);
  EXPECT_EQ(b.state(1), ChunkState::AllClear);
  EXPECT_EQ(b.check_invariants(), "");
}

TEST(ChunkedBitset, ParseRejectsCorruptBytes) {
  ChunkedBitset b({3, 0, 70});
  b.set_all(0, true);
  b.set(2, 0);
  b.set(2, 69);
  const std::vector<uint8_t> good = b.serialize();  // 16 + 9 + 9 + 9 + 16 = 59 bytes
  ASSERT_EQ(good.size(), 59u);
  const std::string src = "scan.mps/chunk 3/selection 'cleaned'";

  // Every truncation fails with a FormatError naming the source.
  for (size_t n = 0; n < good.size(); ++n)
    expect_format_error([&] { ChunkedBitset::parse(good.data(), n, src); }, src);
  expect_format_error([&] { ChunkedBitset::parse(good.data(), 10, src); }, "truncated header");
  expect_format_error([&] { ChunkedBitset::parse(good.data(), 50, src); }, "truncated in chunk 2");
  ChunkedBitset d({70, 3});  // dense chunk 0 (9 + 16 bytes), then chunk 1 at byte 41
  d.set(0, 1);
  const std::vector<uint8_t> dense_first = d.serialize();
  ASSERT_EQ(dense_first.size(), 50u);
  expect_format_error([&] { ChunkedBitset::parse(dense_first.data(), 45, src); },
                      "truncated at chunk 1");
  expect_format_error([&] { ChunkedBitset::parse(good.data(), 30, src); }, "chunk count 3");

  auto with = [&](size_t at, uint8_t v) {
    std::vector<uint8_t> x = good;
    x[at] = v;
    return x;
  };
  expect_format_error([&] { ChunkedBitset::parse(with(0, 'X'), src); }, "bad magic");
  expect_format_error([&] { ChunkedBitset::parse(with(4, 2), src); }, "format version 2");
  expect_format_error([&] { ChunkedBitset::parse(with(8, 200), src); }, "chunk count 200");
  expect_format_error([&] { ChunkedBitset::parse(with(15, 1), src); }, "does not fit");
  expect_format_error([&] { ChunkedBitset::parse(with(24, 9), src); }, "unknown state 9");
  expect_format_error([&] { ChunkedBitset::parse(with(24, 9), src); }, "byte 24");
  // Bit 6 of the second word of chunk 2 is element 70: past the end.
  expect_format_error([&] { ChunkedBitset::parse(with(51, 0x40), src); },
                      "bits set beyond its 70 elements");
  // A chunk size over the limit.
  expect_format_error([&] { ChunkedBitset::parse(with(20, 1), src); }, "at most");
  // A size that no longer matches the dense words that follow.
  expect_format_error([&] { ChunkedBitset::parse(with(34, 200), src); }, "truncated in chunk 2");
  std::vector<uint8_t> longer = good;
  longer.push_back(0);
  expect_format_error([&] { ChunkedBitset::parse(longer, src); }, "1 trailing bytes");

  // Random damage never crashes: it is either rejected or parses into a valid bitset.
  std::mt19937_64 rng(5);
  for (int k = 0; k < 2000; ++k) {
    std::vector<uint8_t> x = good;
    for (int f = 0; f < 1 + int(rng() % 3); ++f) x[rng() % x.size()] ^= uint8_t(1 + rng() % 255);
    try {
      ChunkedBitset y = ChunkedBitset::parse(x, src);
      EXPECT_EQ(y.check_invariants(), "");
    } catch (const FormatError&) {
    }
  }
}

// ==================================================================== typed selections

TEST(Selection, ReprPerKind) {
  Selection v(ElementKind::Vertex, std::vector<uint64_t>{30000, 0});
  v.bits().set_range(0, 0, 27463, true);
  EXPECT_EQ(v.repr(), "VertexSelection (27463)");
  Selection h(ElementKind::Halfedge, std::vector<uint64_t>{10});
  EXPECT_EQ(h.repr(), "HalfedgeSelection (0)");
  Selection e(ElementKind::Edge, std::vector<uint64_t>{10});
  e.select(Edge(0, 4));
  EXPECT_EQ(e.repr(), "EdgeSelection (1)");
  Selection f(ElementKind::Face, std::vector<uint64_t>{4, 4});
  f.select_all();
  EXPECT_EQ(f.repr(), "FaceSelection (8)");
}

TEST(Selection, SelectDeselectAndHandles) {
  Selection s(ElementKind::Vertex, std::vector<uint64_t>{100, 0, 70});
  EXPECT_EQ(s.kind(), ElementKind::Vertex);
  s.select(Vertex(2, 69));
  s.select(std::vector<Vertex>{Vertex(0, 5), Vertex(2, 0), Vertex(0, 99), Vertex(0, 5)});
  EXPECT_EQ(s.n_selected(), 4u);
  EXPECT_TRUE(s.is_selected(Vertex(0, 5)));
  EXPECT_FALSE(s.is_selected(Vertex(0, 6)));
  s.deselect(Vertex(0, 99));
  EXPECT_FALSE(s.is_selected(Vertex(0, 99)));
  const std::vector<Vertex> expected = {Vertex(0, 5), Vertex(2, 0), Vertex(2, 69)};
  EXPECT_EQ(s.selected<Vertex>(), expected);
  std::vector<Handle> untyped = s.selected();
  ASSERT_EQ(untyped.size(), 3u);
  EXPECT_EQ(untyped[1].chunk(), 2u);
  EXPECT_EQ(untyped[1].idx(), 0u);
  s.deselect(std::vector<Vertex>{Vertex(2, 0), Vertex(2, 69)});
  EXPECT_EQ(s.selected<Vertex>(), std::vector<Vertex>{Vertex(0, 5)});
  s.clear();
  EXPECT_EQ(s.n_selected(), 0u);

  // Bad handles: out of the layout (an invalid handle included), and a vector holding one bad
  // handle changes nothing.
  EXPECT_THROW(s.select(Vertex(3, 0)), InvalidArgument);
  EXPECT_THROW(s.select(Vertex(0, 100)), InvalidArgument);
  EXPECT_THROW(s.select(Vertex(1, 0)), InvalidArgument);
  EXPECT_THROW(s.is_selected(Vertex()), InvalidArgument);
  EXPECT_THROW(s.select(std::vector<Vertex>{Vertex(0, 1), Vertex(0, 100)}), InvalidArgument);
  EXPECT_EQ(s.n_selected(), 0u);
}

TEST(Selection, KindMismatchThrows) {
  Selection v(ElementKind::Vertex, std::vector<uint64_t>{10});
  Selection f(ElementKind::Face, std::vector<uint64_t>{10});
  EXPECT_THROW(v.select(Face(0, 1)), InvalidArgument);
  EXPECT_THROW(v.is_selected(Halfedge(0, 1)), InvalidArgument);
  EXPECT_THROW(v.deselect(Edge(0, 1)), InvalidArgument);
  EXPECT_THROW(v.select(std::vector<Face>{Face(0, 1)}), InvalidArgument);
  EXPECT_THROW(v.selected<Face>(), InvalidArgument);
  EXPECT_THROW(v.combine(f), InvalidArgument);
  EXPECT_THROW(v.intersect(f), InvalidArgument);
  EXPECT_THROW(v.subtract(f), InvalidArgument);
  try {
    v.combine(f);
    ADD_FAILURE() << "combine of two kinds did not throw";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("VertexSelection with a FaceSelection"), std::string::npos)
        << e.what();
  }
  // Same kind, different layout.
  Selection v2(ElementKind::Vertex, std::vector<uint64_t>{11});
  EXPECT_THROW(v.combine(v2), InvalidArgument);
  EXPECT_FALSE(v == f);
}

TEST(Selection, BooleanOps) {
  const std::vector<uint64_t> layout = {8, 8};
  Selection a(ElementKind::Face, layout), b(ElementKind::Face, layout);
  a.select(std::vector<Face>{Face(0, 1), Face(0, 2), Face(1, 7)});
  b.select(std::vector<Face>{Face(0, 2), Face(1, 0)});
  Selection u = a, i = a, d = a;
  u.combine(b);
  i.intersect(b);
  d.subtract(b);
  EXPECT_EQ(u.selected<Face>(),
            (std::vector<Face>{Face(0, 1), Face(0, 2), Face(1, 0), Face(1, 7)}));
  EXPECT_EQ(i.selected<Face>(), std::vector<Face>{Face(0, 2)});
  EXPECT_EQ(d.selected<Face>(), (std::vector<Face>{Face(0, 1), Face(1, 7)}));
  Selection n = a;
  n.invert();
  EXPECT_EQ(n.n_selected(), 13u);
  n.invert();
  EXPECT_EQ(n, a);
  EXPECT_EQ(n.repr(), "FaceSelection (3)");
}
