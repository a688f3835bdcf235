// Chunked bitsets and typed selections (see selection.h).
#include "core/selection.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cstring>
#include <functional>

namespace meshpipe {

namespace {

constexpr uint64_t kAllOnes = ~uint64_t(0);

uint64_t n_words(uint64_t n) {
  return (n + 63) / 64;
}
/// The valid bits of the last word of a chunk of `n` (> 0) elements.
uint64_t tail_mask(uint64_t n) {
  unsigned r = unsigned(n % 64);
  return r ? (uint64_t(1) << r) - 1 : kAllOnes;
}

// The word kernels run over whole dense chunks. Without -mpopcnt, GCC turns popcount into a
// library call; on x86-64 Linux each kernel is also compiled for POPCNT and picked at load time
// (not under ThreadSanitizer: the resolvers run during relocation, before its runtime is up).
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__) && \
    !defined(__POPCNT__) && !defined(__SANITIZE_THREAD__)
#define MESHPIPE_POPCNT_CLONES __attribute__((target_clones("popcnt", "default")))
#else
#define MESHPIPE_POPCNT_CLONES
#endif

// dst[i] = op(dst[i], src[i]) for i < n; each returns the popcount of the result.
MESHPIPE_POPCNT_CLONES uint64_t or_words(uint64_t* dst, const uint64_t* src, size_t n) {
  uint64_t c = 0;
  for (size_t i = 0; i < n; ++i) c += uint64_t(__builtin_popcountll(dst[i] |= src[i]));
  return c;
}
MESHPIPE_POPCNT_CLONES uint64_t and_words(uint64_t* dst, const uint64_t* src, size_t n) {
  uint64_t c = 0;
  for (size_t i = 0; i < n; ++i) c += uint64_t(__builtin_popcountll(dst[i] &= src[i]));
  return c;
}
MESHPIPE_POPCNT_CLONES uint64_t andnot_words(uint64_t* dst, const uint64_t* src, size_t n) {
  uint64_t c = 0;
  for (size_t i = 0; i < n; ++i) c += uint64_t(__builtin_popcountll(dst[i] &= ~src[i]));
  return c;
}
/// dst[i] = ~src[i] (dst may be src); returns 0 (the caller knows the count).
uint64_t not_words(uint64_t* dst, const uint64_t* src, size_t n) {
  for (size_t i = 0; i < n; ++i) dst[i] = ~src[i];
  return 0;
}
using WriteKernel = uint64_t (*)(uint64_t*, const uint64_t*, size_t);

MESHPIPE_POPCNT_CLONES uint64_t popcount_words(const uint64_t* a, const uint64_t*, size_t n) {
  uint64_t c = 0;
  for (size_t i = 0; i < n; ++i) c += uint64_t(__builtin_popcountll(a[i]));
  return c;
}
MESHPIPE_POPCNT_CLONES uint64_t and_popcount_words(const uint64_t* a, const uint64_t* b, size_t n) {
  uint64_t c = 0;
  for (size_t i = 0; i < n; ++i) c += uint64_t(__builtin_popcountll(a[i] & b[i]));
  return c;
}
using ReadKernel = uint64_t (*)(const uint64_t*, const uint64_t*, size_t);

/// Chunks of at least this many words are also split across threads (2M elements).
constexpr size_t kParallelWords = size_t(1) << 15;

template <class Kernel, class Dst>
uint64_t run(Kernel kernel, Dst* dst, const uint64_t* src, size_t n) {
  if (n < kParallelWords) return kernel(dst, src, n);
  return tbb::parallel_reduce(
      tbb::blocked_range<size_t>(0, n, kParallelWords / 4), uint64_t(0),
      [&](const tbb::blocked_range<size_t>& r, uint64_t acc) {
        return acc + kernel(dst + r.begin(), src ? src + r.begin() : nullptr, r.size());
      },
      std::plus<uint64_t>());
}

/// Run `fn(c)` for every chunk in parallel.
template <class Fn>
void parallel_chunks(size_t n_chunks, Fn&& fn) {
  tbb::parallel_for(tbb::blocked_range<size_t>(0, n_chunks),
                    [&](const tbb::blocked_range<size_t>& r) {
                      for (size_t c = r.begin(); c != r.end(); ++c) fn(c);
                    });
}

// ---- little-endian encoding (writers advance the cursor `p`)
void put_u32(uint8_t*& p, uint32_t v) {
  for (int i = 0; i < 4; ++i) *p++ = uint8_t(v >> (8 * i));
}
void put_u64(uint8_t*& p, uint64_t v) {
  for (int i = 0; i < 8; ++i) *p++ = uint8_t(v >> (8 * i));
}
uint32_t get_u32(const uint8_t* p) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= uint32_t(p[i]) << (8 * i);
  return v;
}
uint64_t get_u64(const uint8_t* p) {
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= uint64_t(p[i]) << (8 * i);
  return v;
}
void put_words(uint8_t*& p, const std::vector<uint64_t>& words) {
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
  if (!words.empty()) std::memcpy(p, words.data(), words.size() * 8);
  p += words.size() * 8;
#else
  for (uint64_t w : words) put_u64(p, w);
#endif
}
void get_words(const uint8_t* p, std::vector<uint64_t>& words) {
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
  if (!words.empty()) std::memcpy(words.data(), p, words.size() * 8);
#else
  for (size_t w = 0; w < words.size(); ++w) words[w] = get_u64(p + 8 * w);
#endif
}

/// For each byte value b, the 8 bytes (bit k of b) for k = 0..7: expands bits into a mask.
struct ByteSpread {
  uint8_t bytes[256][8];
  ByteSpread() {
    for (int b = 0; b < 256; ++b)
      for (int k = 0; k < 8; ++k) bytes[b][k] = uint8_t((b >> k) & 1);
  }
};

/// Bit k of the result = (p[k] != 0), for k = 0..7.
uint64_t pack_bytes(const uint8_t* p) {
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
  constexpr uint64_t kLow7 = 0x7f7f7f7f7f7f7f7full;
  uint64_t v;
  std::memcpy(&v, p, 8);
  // High bit of each byte set iff the byte is nonzero, moved down to 0/1 per byte.
  const uint64_t ones = ((((v & kLow7) + kLow7) | v) >> 7) & 0x0101010101010101ull;
  // Multiplying gathers byte k's bit at bit 56 + k (no carries reach those bits).
  return (ones * 0x0102040810204080ull) >> 56;
#else
  uint64_t bits = 0;
  for (int k = 0; k < 8; ++k) bits |= uint64_t(p[k] != 0) << k;
  return bits;
#endif
}

constexpr char kMagic[4] = {'M', 'P', 'B', 'S'};
constexpr uint32_t kFormatVersion = 1;
constexpr size_t kHeaderBytes = 16;
constexpr size_t kChunkHeaderBytes = 9;

}  // namespace

// ==================================================================== ChunkedBitset

ChunkedBitset::ChunkedBitset(std::vector<uint64_t> chunk_sizes) : sizes_(std::move(chunk_sizes)) {
  if (sizes_.size() > kMaxChunks)
    throw InvalidArgument("ChunkedBitset: " + std::to_string(sizes_.size()) + " chunks, at most " +
                          std::to_string(kMaxChunks) + " allowed");
  for (size_t c = 0; c < sizes_.size(); ++c)
    if (sizes_[c] > kMaxChunkSize)
      throw InvalidArgument("ChunkedBitset: chunk " + std::to_string(c) + " has " +
                            std::to_string(sizes_[c]) + " elements, at most " +
                            std::to_string(kMaxChunkSize) + " allowed");
  entries_.resize(sizes_.size());
}

const ChunkedBitset::Entry& ChunkedBitset::entry(uint32_t chunk) const {
  if (chunk >= entries_.size())
    throw InvalidArgument("ChunkedBitset: chunk " + std::to_string(chunk) + " out of range (" +
                          std::to_string(entries_.size()) + " chunks)");
  return entries_[chunk];
}
ChunkedBitset::Entry& ChunkedBitset::entry(uint32_t chunk) {
  return const_cast<Entry&>(static_cast<const ChunkedBitset&>(*this).entry(chunk));
}

void ChunkedBitset::check_index(uint32_t chunk, uint64_t index) const {
  entry(chunk);
  if (index >= sizes_[chunk])
    throw InvalidArgument("ChunkedBitset: index " + std::to_string(index) +
                          " out of range for chunk " + std::to_string(chunk) + " (" +
                          std::to_string(sizes_[chunk]) + " elements)");
}

void ChunkedBitset::check_layout(const ChunkedBitset& other, const char* op) const {
  if (same_layout(other)) return;
  std::string why;
  if (sizes_.size() != other.sizes_.size()) {
    why = std::to_string(sizes_.size()) + " chunks vs " + std::to_string(other.sizes_.size());
  } else {
    for (size_t c = 0; c < sizes_.size(); ++c)
      if (sizes_[c] != other.sizes_[c]) {
        why = "chunk " + std::to_string(c) + " has " + std::to_string(sizes_[c]) + " vs " +
              std::to_string(other.sizes_[c]) + " elements";
        break;
      }
  }
  throw InvalidArgument(std::string("ChunkedBitset::") + op + ": chunk layouts differ (" + why +
                        ")");
}

uint64_t ChunkedBitset::chunk_size(uint32_t chunk) const {
  entry(chunk);
  return sizes_[chunk];
}

uint64_t ChunkedBitset::size() const {
  uint64_t n = 0;
  for (uint64_t s : sizes_) n += s;
  return n;
}

ChunkState ChunkedBitset::state(uint32_t chunk) const {
  return entry(chunk).state;
}

// ---------------------------------------------------------------- per-entry helpers

namespace {
// These take the parts of an entry so that they need no access to the private Entry type.

/// Make an entry uniform (frees its words). An empty chunk is always AllClear.
void make_uniform(std::vector<uint64_t>& words, uint64_t& count, ChunkState& state, uint64_t n,
                  bool value) {
  std::vector<uint64_t>().swap(words);
  count = 0;
  state = (value && n > 0) ? ChunkState::AllSet : ChunkState::AllClear;
}
/// Materialize an entry as Dense with every bit `value` (n > 0); not canonical until changed.
void make_dense(std::vector<uint64_t>& words, uint64_t& count, ChunkState& state, uint64_t n,
                bool value) {
  words.assign(n_words(n), value ? kAllOnes : 0);
  if (value) words.back() &= tail_mask(n);
  count = value ? n : 0;
  state = ChunkState::Dense;
}
/// Collapse a dense entry that became uniform.
void normalize(std::vector<uint64_t>& words, uint64_t& count, ChunkState& state, uint64_t n) {
  if (state != ChunkState::Dense) return;
  if (count == 0)
    make_uniform(words, count, state, n, false);
  else if (count == n)
    make_uniform(words, count, state, n, true);
}
}  // namespace

// ---------------------------------------------------------------- bits

bool ChunkedBitset::test(uint32_t chunk, uint64_t index) const {
  check_index(chunk, index);
  const Entry& e = entries_[chunk];
  switch (e.state) {
    case ChunkState::AllClear:
      return false;
    case ChunkState::AllSet:
      return true;
    case ChunkState::Dense:
      break;
  }
  return (e.words[index >> 6] >> (index & 63)) & 1;
}

void ChunkedBitset::set(uint32_t chunk, uint64_t index, bool value) {
  check_index(chunk, index);
  Entry& e = entries_[chunk];
  const uint64_t n = sizes_[chunk];
  if (e.state == ChunkState::AllClear) {
    if (!value) return;
    make_dense(e.words, e.count, e.state, n, false);
  } else if (e.state == ChunkState::AllSet) {
    if (value) return;
    make_dense(e.words, e.count, e.state, n, true);
  }
  uint64_t& w = e.words[index >> 6];
  const uint64_t bit = uint64_t(1) << (index & 63);
  if (bool(w & bit) == value) return;
  w ^= bit;
  if (value)
    ++e.count;
  else
    --e.count;
  normalize(e.words, e.count, e.state, n);
}

void ChunkedBitset::set_range(uint32_t chunk, uint64_t begin, uint64_t end, bool value) {
  entry(chunk);
  const uint64_t n = sizes_[chunk];
  if (begin > end || end > n)
    throw InvalidArgument("ChunkedBitset::set_range: [" + std::to_string(begin) + ", " +
                          std::to_string(end) + ") is not a range of chunk " +
                          std::to_string(chunk) + " (" + std::to_string(n) + " elements)");
  if (begin == end) return;
  if (begin == 0 && end == n) return set_all(chunk, value);
  Entry& e = entries_[chunk];
  if (e.state == (value ? ChunkState::AllSet : ChunkState::AllClear)) return;
  if (e.state != ChunkState::Dense) make_dense(e.words, e.count, e.state, n, !value);
  const uint64_t first = begin >> 6, last = (end - 1) >> 6;
  for (uint64_t w = first; w <= last; ++w) {
    uint64_t mask = kAllOnes;
    if (w == first) mask &= kAllOnes << (begin & 63);
    if (w == last) mask &= tail_mask(end);  // end's bits within its last word
    const uint64_t old = e.words[w];
    const uint64_t now = value ? (old | mask) : (old & ~mask);
    e.words[w] = now;
    e.count = e.count + uint64_t(__builtin_popcountll(now)) - uint64_t(__builtin_popcountll(old));
  }
  normalize(e.words, e.count, e.state, n);
}

void ChunkedBitset::set_all(uint32_t chunk, bool value) {
  Entry& e = entry(chunk);
  make_uniform(e.words, e.count, e.state, sizes_[chunk], value);
}

void ChunkedBitset::fill(bool value) {
  for (size_t c = 0; c < entries_.size(); ++c) {
    Entry& e = entries_[c];
    make_uniform(e.words, e.count, e.state, sizes_[c], value);
  }
}

// ---------------------------------------------------------------- counts

uint64_t ChunkedBitset::count(uint32_t chunk) const {
  const Entry& e = entry(chunk);
  switch (e.state) {
    case ChunkState::AllClear:
      return 0;
    case ChunkState::AllSet:
      return sizes_[chunk];
    case ChunkState::Dense:
      break;
  }
  return e.count;
}

uint64_t ChunkedBitset::count() const {
  return tbb::parallel_reduce(
      tbb::blocked_range<size_t>(0, entries_.size(), 1024), uint64_t(0),
      [&](const tbb::blocked_range<size_t>& r, uint64_t acc) {
        for (size_t c = r.begin(); c != r.end(); ++c) acc += count(uint32_t(c));
        return acc;
      },
      std::plus<uint64_t>());
}

uint64_t ChunkedBitset::count_intersection(const ChunkedBitset& other) const {
  check_layout(other, "count_intersection");
  return tbb::parallel_reduce(
      tbb::blocked_range<size_t>(0, entries_.size()), uint64_t(0),
      [&](const tbb::blocked_range<size_t>& r, uint64_t acc) {
        for (size_t c = r.begin(); c != r.end(); ++c) {
          const Entry& a = entries_[c];
          const Entry& b = other.entries_[c];
          if (a.state == ChunkState::AllClear || b.state == ChunkState::AllClear) continue;
          if (a.state == ChunkState::AllSet)
            acc += other.count(uint32_t(c));
          else if (b.state == ChunkState::AllSet)
            acc += a.count;
          else
            acc +=
                run(ReadKernel(and_popcount_words), a.words.data(), b.words.data(), a.words.size());
        }
        return acc;
      },
      std::plus<uint64_t>());
}

bool ChunkedBitset::none() const {
  for (const Entry& e : entries_)
    if (e.state != ChunkState::AllClear) return false;
  return true;
}

bool ChunkedBitset::all() const {
  for (size_t c = 0; c < entries_.size(); ++c)
    if (entries_[c].state != ChunkState::AllSet && sizes_[c] > 0) return false;
  return true;
}

// ---------------------------------------------------------------- Boolean operations

void ChunkedBitset::invert() {
  parallel_chunks(entries_.size(), [&](size_t c) {
    Entry& e = entries_[c];
    const uint64_t n = sizes_[c];
    switch (e.state) {
      case ChunkState::AllClear:
        make_uniform(e.words, e.count, e.state, n, true);
        break;
      case ChunkState::AllSet:
        make_uniform(e.words, e.count, e.state, n, false);
        break;
      case ChunkState::Dense:
        run(WriteKernel(not_words), e.words.data(), e.words.data(), e.words.size());
        e.words.back() &= tail_mask(n);
        e.count = n - e.count;  // stays strictly between 0 and n
        break;
    }
  });
}

void ChunkedBitset::combine(const ChunkedBitset& other) {
  check_layout(other, "combine");
  if (&other == this) return;
  parallel_chunks(entries_.size(), [&](size_t c) {
    Entry& a = entries_[c];
    const Entry& b = other.entries_[c];
    const uint64_t n = sizes_[c];
    if (a.state == ChunkState::AllSet || b.state == ChunkState::AllClear) return;
    if (b.state == ChunkState::AllSet) {
      make_uniform(a.words, a.count, a.state, n, true);
    } else if (a.state == ChunkState::AllClear) {
      a = b;
    } else {
      a.count = run(WriteKernel(or_words), a.words.data(), b.words.data(), a.words.size());
      normalize(a.words, a.count, a.state, n);
    }
  });
}

void ChunkedBitset::intersect(const ChunkedBitset& other) {
  check_layout(other, "intersect");
  if (&other == this) return;
  parallel_chunks(entries_.size(), [&](size_t c) {
    Entry& a = entries_[c];
    const Entry& b = other.entries_[c];
    const uint64_t n = sizes_[c];
    if (a.state == ChunkState::AllClear || b.state == ChunkState::AllSet) return;
    if (b.state == ChunkState::AllClear) {
      make_uniform(a.words, a.count, a.state, n, false);
    } else if (a.state == ChunkState::AllSet) {
      a = b;
    } else {
      a.count = run(WriteKernel(and_words), a.words.data(), b.words.data(), a.words.size());
      normalize(a.words, a.count, a.state, n);
    }
  });
}

void ChunkedBitset::subtract(const ChunkedBitset& other) {
  check_layout(other, "subtract");
  if (&other == this) return fill(false);
  parallel_chunks(entries_.size(), [&](size_t c) {
    Entry& a = entries_[c];
    const Entry& b = other.entries_[c];
    const uint64_t n = sizes_[c];
    if (a.state == ChunkState::AllClear || b.state == ChunkState::AllClear) return;
    if (b.state == ChunkState::AllSet) {
      make_uniform(a.words, a.count, a.state, n, false);
    } else if (a.state == ChunkState::AllSet) {
      // a = ~b: b is dense, so the result is too.
      a.words.resize(b.words.size());
      run(WriteKernel(not_words), a.words.data(), b.words.data(), a.words.size());
      a.words.back() &= tail_mask(n);
      a.count = n - b.count;
      a.state = ChunkState::Dense;
    } else {
      a.count = run(WriteKernel(andnot_words), a.words.data(), b.words.data(), a.words.size());
      normalize(a.words, a.count, a.state, n);
    }
  });
}

bool ChunkedBitset::operator==(const ChunkedBitset& other) const {
  if (sizes_ != other.sizes_) return false;
  for (size_t c = 0; c < entries_.size(); ++c) {
    const Entry& a = entries_[c];
    const Entry& b = other.entries_[c];
    if (a.state != b.state) return false;
    if (a.state == ChunkState::Dense && (a.count != b.count || a.words != b.words)) return false;
  }
  return true;
}

size_t ChunkedBitset::memory_bytes() const {
  size_t bytes =
      sizeof(*this) + sizes_.capacity() * sizeof(uint64_t) + entries_.capacity() * sizeof(Entry);
  for (const Entry& e : entries_) bytes += e.words.capacity() * sizeof(uint64_t);
  return bytes;
}

// ---------------------------------------------------------------- iteration

ChunkedBitset::SetIterator& ChunkedBitset::SetIterator::operator++() {
  if (!words_) {
    ++index_;
    return *this;
  }
  bits_ &= bits_ - 1;
  while (bits_ == 0) {
    if (++word_ == n_words_) {
      index_ = end_;
      return *this;
    }
    bits_ = words_[word_];
  }
  index_ = word_ * 64 + uint64_t(__builtin_ctzll(bits_));
  return *this;
}

ChunkedBitset::SetRange ChunkedBitset::set_indices(uint32_t chunk) const {
  const Entry& e = entry(chunk);
  SetRange r;
  r.first.end_ = r.last.end_ = sizes_[chunk];
  r.last.index_ = sizes_[chunk];
  switch (e.state) {
    case ChunkState::AllClear:
      r.first.index_ = sizes_[chunk];
      break;
    case ChunkState::AllSet:
      r.first.index_ = 0;
      break;
    case ChunkState::Dense:
      r.first.words_ = e.words.data();
      r.first.n_words_ = e.words.size();
      r.first.word_ = 0;
      r.first.bits_ = e.words[0];
      // A dense chunk has a set bit: start at it (++ from a virtual bit below word 0's first).
      while (r.first.bits_ == 0) r.first.bits_ = e.words[++r.first.word_];
      r.first.index_ = r.first.word_ * 64 + uint64_t(__builtin_ctzll(r.first.bits_));
      break;
  }
  return r;
}

// ---------------------------------------------------------------- masks

void ChunkedBitset::to_mask(uint32_t chunk, uint8_t* out) const {
  const Entry& e = entry(chunk);
  const uint64_t n = sizes_[chunk];
  if (n == 0) return;
  if (e.state != ChunkState::Dense) {
    std::memset(out, e.state == ChunkState::AllSet ? 1 : 0, n);
    return;
  }
  // Whole words eight bits at a time through a table of byte patterns, then the tail.
  static const ByteSpread spread;
  const uint64_t full = n / 64;
  for (uint64_t w = 0; w < full; ++w) {
    const uint64_t bits = e.words[w];
    for (int k = 0; k < 8; ++k)
      std::memcpy(out + w * 64 + 8 * k, spread.bytes[(bits >> (8 * k)) & 0xff], 8);
  }
  for (uint64_t i = full * 64; i < n; ++i) out[i] = uint8_t((e.words[full] >> (i & 63)) & 1);
}

std::vector<uint8_t> ChunkedBitset::to_mask(uint32_t chunk) const {
  std::vector<uint8_t> out(chunk_size(chunk));
  to_mask(chunk, out.data());
  return out;
}

void ChunkedBitset::from_mask(uint32_t chunk, const uint8_t* mask, uint64_t n) {
  Entry& e = entry(chunk);
  if (n != sizes_[chunk])
    throw InvalidArgument("ChunkedBitset::from_mask: mask of " + std::to_string(n) +
                          " elements for chunk " + std::to_string(chunk) + " of " +
                          std::to_string(sizes_[chunk]));
  if (n == 0) return make_uniform(e.words, e.count, e.state, n, false);
  std::vector<uint64_t> words(n_words(n), 0);
  const uint64_t full = n / 64;
  for (uint64_t w = 0; w < full; ++w) {
    uint64_t bits = 0;
    for (int k = 0; k < 8; ++k) bits |= pack_bytes(mask + w * 64 + 8 * k) << (8 * k);
    words[w] = bits;
  }
  for (uint64_t i = full * 64; i < n; ++i) words[full] |= uint64_t(mask[i] != 0) << (i & 63);
  e.count = run(ReadKernel(popcount_words), words.data(), nullptr, words.size());
  e.words = std::move(words);
  e.state = ChunkState::Dense;
  normalize(e.words, e.count, e.state, n);
}

// ---------------------------------------------------------------- storage

std::vector<uint8_t> ChunkedBitset::serialize() const {
  size_t bytes = kHeaderBytes + entries_.size() * kChunkHeaderBytes;
  for (const Entry& e : entries_) bytes += e.words.size() * 8;
  std::vector<uint8_t> out(bytes);
  uint8_t* p = out.data();
  for (char m : kMagic) *p++ = uint8_t(m);
  put_u32(p, kFormatVersion);
  put_u64(p, entries_.size());
  for (size_t c = 0; c < entries_.size(); ++c) {
    put_u64(p, sizes_[c]);
    *p++ = uint8_t(entries_[c].state);
    if (entries_[c].state == ChunkState::Dense) put_words(p, entries_[c].words);
  }
  return out;
}

ChunkedBitset ChunkedBitset::parse(const uint8_t* data, size_t size, const std::string& source) {
  auto fail = [&](size_t offset, const std::string& what) -> FormatError {
    return FormatError(source, byte_at(offset), "corrupt selection: " + what);
  };
  if (size < kHeaderBytes)
    throw fail(0, "truncated header (" + std::to_string(size) + " bytes, need " +
                      std::to_string(kHeaderBytes) + ")");
  if (std::memcmp(data, kMagic, 4) != 0) throw fail(0, "bad magic (not a MeshPipe selection)");
  const uint32_t version = get_u32(data + 4);
  if (version != kFormatVersion)
    throw fail(4, "unsupported format version " + std::to_string(version) + " (this build reads " +
                      std::to_string(kFormatVersion) + ")");
  const uint64_t n_chunks = get_u64(data + 8);
  const size_t room = size - kHeaderBytes;
  if (n_chunks > kMaxChunks || n_chunks > room / kChunkHeaderBytes)
    throw fail(8, "chunk count " + std::to_string(n_chunks) + " does not fit in the " +
                      std::to_string(room) + " bytes that follow the header");

  ChunkedBitset out;
  out.sizes_.resize(n_chunks);
  out.entries_.resize(n_chunks);
  size_t at = kHeaderBytes;
  for (size_t c = 0; c < n_chunks; ++c) {
    const std::string name = "chunk " + std::to_string(c);
    if (size - at < kChunkHeaderBytes)
      throw fail(at, "truncated at " + name + " (" + std::to_string(size - at) +
                         " bytes left, its header needs " + std::to_string(kChunkHeaderBytes) +
                         ")");
    const uint64_t n = get_u64(data + at);
    if (n > kMaxChunkSize)
      throw fail(at, name + " has " + std::to_string(n) + " elements, at most " +
                         std::to_string(kMaxChunkSize) + " allowed");
    const uint8_t tag = data[at + 8];
    at += kChunkHeaderBytes;
    out.sizes_[c] = n;
    Entry& e = out.entries_[c];
    if (tag == uint8_t(ChunkState::AllClear) || tag == uint8_t(ChunkState::AllSet)) {
      make_uniform(e.words, e.count, e.state, n, tag == uint8_t(ChunkState::AllSet));
      continue;
    }
    if (tag != uint8_t(ChunkState::Dense))
      throw fail(at - 1, name + " has unknown state " + std::to_string(tag) +
                             " (0 = all clear, 1 = all set, 2 = dense)");
    const uint64_t nw = n_words(n);
    if ((size - at) / 8 < nw)
      throw fail(at, "truncated in " + name + ": " + std::to_string(nw * 8) +
                         " bytes of bits needed, " + std::to_string(size - at) + " left");
    e.words.resize(nw);
    get_words(data + at, e.words);
    if (nw > 0 && (e.words.back() & ~tail_mask(n)) != 0)
      throw fail(at + (nw - 1) * 8,
                 name + " has bits set beyond its " + std::to_string(n) + " elements");
    at += nw * 8;
    e.state = ChunkState::Dense;
    e.count = run(ReadKernel(popcount_words), e.words.data(), nullptr, nw);
    normalize(e.words, e.count, e.state, n);
  }
  if (at != size)
    throw fail(at, std::to_string(size - at) + " trailing bytes after the last chunk");
  return out;
}

std::string ChunkedBitset::check_invariants() const {
  if (sizes_.size() != entries_.size()) return "layout and entries differ in length";
  std::vector<uint64_t> recount(entries_.size(), 0);
  parallel_chunks(entries_.size(), [&](size_t c) {
    const Entry& e = entries_[c];
    if (e.state == ChunkState::Dense)
      recount[c] = run(ReadKernel(popcount_words), e.words.data(), nullptr, e.words.size());
  });
  for (size_t c = 0; c < entries_.size(); ++c) {
    const Entry& e = entries_[c];
    const uint64_t n = sizes_[c];
    const std::string name = "chunk " + std::to_string(c) + ": ";
    switch (e.state) {
      case ChunkState::AllClear:
      case ChunkState::AllSet:
        if (!e.words.empty() || e.words.capacity() != 0) return name + "uniform but holds words";
        if (e.state == ChunkState::AllSet && n == 0) return name + "empty but AllSet";
        break;
      case ChunkState::Dense:
        if (e.words.size() != n_words(n)) return name + "wrong number of words";
        if ((e.words.back() & ~tail_mask(n)) != 0) return name + "bits set past the end";
        if (recount[c] != e.count)
          return name + "count " + std::to_string(e.count) + " but " + std::to_string(recount[c]) +
                 " bits set";
        if (e.count == 0 || e.count == n) return name + "dense but uniform";
        break;
      default:
        return name + "bad state";
    }
  }
  return {};
}

// ==================================================================== Selection

const char* element_kind_name(ElementKind kind) {
  switch (kind) {
    case ElementKind::Vertex:
      return "Vertex";
    case ElementKind::Halfedge:
      return "Halfedge";
    case ElementKind::Edge:
      return "Edge";
    case ElementKind::Face:
      return "Face";
  }
  return "Unknown";
}

void Selection::throw_kind_mismatch(const char* what, ElementKind given) const {
  throw InvalidArgument(std::string("Selection::") + what + ": " + element_kind_name(given) +
                        " handle given to a " + element_kind_name(kind_) + "Selection");
}

void Selection::check_handle(uint32_t chunk, uint32_t index) const {
  if (chunk >= bits_.n_chunks() || index >= bits_.chunk_size(chunk))
    throw InvalidArgument(std::string(element_kind_name(kind_)) + "(" + std::to_string(chunk) +
                          ":" + std::to_string(index) + ") is outside the selection's layout (" +
                          std::to_string(bits_.n_chunks()) + " chunks" +
                          (chunk < bits_.n_chunks()
                               ? ", chunk " + std::to_string(chunk) + " has " +
                                     std::to_string(bits_.chunk_size(chunk)) + " elements"
                               : std::string()) +
                          ")");
}

void Selection::check_other(const Selection& other, const char* what) const {
  if (other.kind_ != kind_)
    throw InvalidArgument(std::string("Selection::") + what + ": cannot mix a " +
                          element_kind_name(kind_) + "Selection with a " +
                          element_kind_name(other.kind_) + "Selection");
}

void Selection::combine(const Selection& other) {
  check_other(other, "combine");
  bits_.combine(other.bits_);
}

void Selection::intersect(const Selection& other) {
  check_other(other, "intersect");
  bits_.intersect(other.bits_);
}

void Selection::subtract(const Selection& other) {
  check_other(other, "subtract");
  bits_.subtract(other.bits_);
}

std::string Selection::repr() const {
  return std::string(element_kind_name(kind_)) + "Selection (" + std::to_string(n_selected()) + ")";
}

}  // namespace meshpipe
