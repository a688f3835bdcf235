// Selections: chunked bitsets over the elements of a chunked mesh, and typed selections of
// vertices, halfedges, edges or faces on top of them.
//
// A ChunkedBitset has one entry per chunk, in one of three states: all clear, all set, or dense
// (one bit per element of the chunk, in 64-bit words). Uniform chunks take no memory beyond
// their entry, so "everything" or "nothing" over a billion-element scan costs a few bytes per
// chunk. Counts and Boolean operations work chunk by chunk in parallel (TBB) and never touch
// the geometry.
//
// Canonical form (an invariant every operation keeps): a chunk is Dense only if some but not
// all of its elements are set; a dense chunk whose bits become all zero or all one collapses
// back to AllClear / AllSet, and a uniform chunk is only materialized as Dense when a single
// bit or range makes it non-uniform. An empty chunk (0 elements) is always AllClear. Two
// bitsets with the same bits therefore have the same representation, and memory_bytes() is
// small whenever the selection is mostly uniform per chunk.
//
// Thread safety: const member functions may run concurrently. Mutating member functions that
// take a chunk (set, set_range, set_all, from_mask) touch only that chunk's entry, so different
// threads may mutate different chunks at the same time (e.g. inside for_each_chunk); the same
// chunk must not be mutated concurrently, nor read while it is mutated.
#pragma once

#include <cstddef>
#include <cstdint>
#include <iterator>
#include <string>
#include <type_traits>
#include <vector>

#include "core/error.h"
#include "core/handles.h"

namespace meshpipe {

/// The representation of one chunk of a ChunkedBitset.
enum class ChunkState : uint8_t {
  AllClear = 0,  ///< no element of the chunk is set (also every empty chunk)
  AllSet = 1,    ///< every element of the chunk is set
  Dense = 2,     ///< some but not all: one bit per element
};

/// A bitset over the elements of a chunked mesh, one entry per chunk.
///
/// Chunks are numbered 0 .. n_chunks()-1 and element indices inside chunk `c` are
/// 0 .. chunk_size(c)-1, matching the (chunk, local index) of mesh handles. Every function
/// taking a chunk or an index throws InvalidArgument when it is out of range.
class ChunkedBitset {
 public:
  /// Largest chunk size: local indices are 32-bit and 0xffffffff is the invalid index.
  static constexpr uint64_t kMaxChunkSize = 0xffffffffull;
  /// Largest number of chunks (chunk ids are 32-bit).
  static constexpr uint64_t kMaxChunks = 0xffffffffull;

  /// An empty bitset of no chunks.
  ChunkedBitset() = default;
  /// An all-clear bitset with the given layout.
  /// @param chunk_sizes  number of elements of each chunk, each <= kMaxChunkSize (0 allowed);
  ///                     at most kMaxChunks entries
  /// @throws InvalidArgument if a size or the number of chunks is too large
  explicit ChunkedBitset(std::vector<uint64_t> chunk_sizes);

  // ---------------------------------------------------------------- layout

  /// Number of chunks.
  size_t n_chunks() const { return sizes_.size(); }
  /// Number of elements of chunk `chunk` (< n_chunks()).
  uint64_t chunk_size(uint32_t chunk) const;
  /// The element count of every chunk (the layout).
  const std::vector<uint64_t>& chunk_sizes() const { return sizes_; }
  /// Total number of elements over all chunks.
  uint64_t size() const;
  /// True if `other` has the same number of chunks with the same sizes (Boolean ops need it).
  bool same_layout(const ChunkedBitset& other) const { return sizes_ == other.sizes_; }
  /// The representation of chunk `chunk` (< n_chunks()).
  ChunkState state(uint32_t chunk) const;

  // ---------------------------------------------------------------- bits

  /// The bit of element `index` (< chunk_size(chunk)) of chunk `chunk` (< n_chunks()).
  bool test(uint32_t chunk, uint64_t index) const;
  /// Set (value true) or clear (value false) one bit; a uniform chunk becomes Dense only if the
  /// bit changes, and a dense chunk collapses when it becomes uniform. O(1) unless the chunk
  /// is (de)materialized, which is O(chunk_size / 64).
  /// @param chunk  < n_chunks()
  /// @param index  < chunk_size(chunk)
  void set(uint32_t chunk, uint64_t index, bool value = true);
  /// Set or clear the bits of elements [begin, end) of chunk `chunk`.
  /// @param chunk  < n_chunks()
  /// @param begin  first element, <= end
  /// @param end    one past the last element, <= chunk_size(chunk); begin == end does nothing
  void set_range(uint32_t chunk, uint64_t begin, uint64_t end, bool value);
  /// Set or clear every bit of chunk `chunk` (< n_chunks()); frees its dense words.
  void set_all(uint32_t chunk, bool value);
  /// Set or clear every bit of every chunk.
  void fill(bool value);

  // ---------------------------------------------------------------- counts

  /// Number of set bits over all chunks (parallel over chunks). Dense chunks keep their
  /// popcount up to date, so this is O(n_chunks()), not O(size()).
  uint64_t count() const;
  /// Number of set bits of chunk `chunk` (< n_chunks()), O(1).
  uint64_t count(uint32_t chunk) const;
  /// Number of bits set in both this and `other` (popcount of the AND, without building it),
  /// e.g. to count a selection over a mask of owned elements.
  /// @param other  same layout as this
  /// @throws InvalidArgument if the layouts differ
  uint64_t count_intersection(const ChunkedBitset& other) const;
  /// True if no bit is set.
  bool none() const;
  /// True if every bit is set (also true for a bitset of no elements).
  bool all() const;

  // ---------------------------------------------------------------- Boolean operations
  // Each works chunk by chunk in parallel, keeps uniform chunks compact and materializes a
  // dense chunk only where the result needs one. `other` may be *this.

  /// Flip every bit (within each chunk's size; empty chunks stay AllClear).
  void invert();
  /// this |= other.
  /// @param other  same layout as this
  /// @throws InvalidArgument if the layouts differ
  void combine(const ChunkedBitset& other);
  /// this &= other.
  /// @param other  same layout as this
  /// @throws InvalidArgument if the layouts differ
  void intersect(const ChunkedBitset& other);
  /// this &= ~other (remove the bits set in other).
  /// @param other  same layout as this
  /// @throws InvalidArgument if the layouts differ
  void subtract(const ChunkedBitset& other);

  /// Same layout and same bits.
  bool operator==(const ChunkedBitset& other) const;
  bool operator!=(const ChunkedBitset& other) const { return !(*this == other); }

  /// Bytes held in memory: the object, the layout, the chunk entries and the dense words.
  size_t memory_bytes() const;

  // ---------------------------------------------------------------- iteration

  /// Forward iterator over the set indices of one chunk, ascending. Any mutation of that chunk
  /// invalidates it.
  class SetIterator {
   public:
    using iterator_category = std::forward_iterator_tag;
    using value_type = uint64_t;
    using difference_type = std::ptrdiff_t;
    using pointer = const uint64_t*;
    using reference = uint64_t;

    SetIterator() = default;
    uint64_t operator*() const { return index_; }
    SetIterator& operator++();
    SetIterator operator++(int) {
      SetIterator old = *this;
      ++*this;
      return old;
    }
    bool operator==(const SetIterator& o) const { return index_ == o.index_; }
    bool operator!=(const SetIterator& o) const { return index_ != o.index_; }

   private:
    friend class ChunkedBitset;
    const uint64_t* words_ = nullptr;  // null: every index up to end_ is set
    uint64_t n_words_ = 0;
    uint64_t word_ = 0;   // index of the current word
    uint64_t bits_ = 0;   // bits of the current word not visited yet (current one included)
    uint64_t index_ = 0;  // current index, end_ at the end
    uint64_t end_ = 0;    // the chunk size
  };
  /// The set indices of one chunk as a range: `for (uint64_t i : bits.set_indices(c))`.
  struct SetRange {
    SetIterator first, last;
    SetIterator begin() const { return first; }
    SetIterator end() const { return last; }
  };
  /// The set indices of chunk `chunk` (< n_chunks()), ascending.
  SetRange set_indices(uint32_t chunk) const;

  /// Call `fn(uint64_t index)` for every set index of chunk `chunk` (< n_chunks()), ascending.
  /// `fn` must not mutate this chunk.
  template <class Fn>
  void for_each_set(uint32_t chunk, Fn&& fn) const {
    const Entry& e = entry(chunk);
    if (e.state == ChunkState::AllSet) {
      for (uint64_t i = 0, n = sizes_[chunk]; i < n; ++i) fn(i);
    } else if (e.state == ChunkState::Dense) {
      for (size_t w = 0; w < e.words.size(); ++w)
        for (uint64_t bits = e.words[w]; bits; bits &= bits - 1)
          fn(uint64_t(w) * 64 + uint64_t(__builtin_ctzll(bits)));
    }
  }

  // ---------------------------------------------------------------- masks (numpy bool arrays)

  /// Write chunk `chunk` (< n_chunks()) as bytes, 1 = set, 0 = clear.
  /// @param out  chunk_size(chunk) writable bytes
  void to_mask(uint32_t chunk, uint8_t* out) const;
  /// Chunk `chunk` (< n_chunks()) as a vector of chunk_size(chunk) bytes, 1 = set.
  std::vector<uint8_t> to_mask(uint32_t chunk) const;
  /// Replace chunk `chunk` (< n_chunks()) by a byte mask (nonzero = set), stored compactly.
  /// @param mask  `n` readable bytes
  /// @param n     must equal chunk_size(chunk)
  /// @throws InvalidArgument if n != chunk_size(chunk)
  void from_mask(uint32_t chunk, const uint8_t* mask, uint64_t n);

  // ---------------------------------------------------------------- storage

  /// The bitset as bytes, little-endian: header "MPBS", u32 format version (1), u64 number of
  /// chunks; then per chunk u64 size, u8 state (ChunkState) and, for Dense only,
  /// ceil(size / 64) u64 words (bit i of the chunk is bit i % 64 of word i / 64).
  std::vector<uint8_t> serialize() const;
  /// Read bytes written by serialize(). Validates everything (magic, version, sizes, states,
  /// lengths, no bits beyond a chunk's size, no trailing bytes) and returns the canonical form
  /// (a stored dense chunk that is uniform comes back AllClear / AllSet).
  /// @param data    `size` readable bytes
  /// @param source  names the bytes in error messages (a file or "store/chunk 3/selection x")
  /// @throws FormatError naming `source` and the byte offset on corrupt or truncated input
  static ChunkedBitset parse(const uint8_t* data, size_t size,
                             const std::string& source = "selection");
  /// Same, from a vector.
  static ChunkedBitset parse(const std::vector<uint8_t>& bytes,
                             const std::string& source = "selection") {
    return parse(bytes.data(), bytes.size(), source);
  }

  /// Check the canonical-form invariants by recounting every dense chunk (parallel popcount).
  /// @return empty if they hold, else a description of the first violation (for tests)
  std::string check_invariants() const;

 private:
  struct Entry {
    std::vector<uint64_t> words;  // Dense only: ceil(size / 64) words, bits past size zero
    uint64_t count = 0;           // Dense only: number of set bits, 0 < count < size
    ChunkState state = ChunkState::AllClear;
  };
  const Entry& entry(uint32_t chunk) const;
  Entry& entry(uint32_t chunk);
  void check_index(uint32_t chunk, uint64_t index) const;
  void check_layout(const ChunkedBitset& other, const char* op) const;

  std::vector<uint64_t> sizes_;
  std::vector<Entry> entries_;
};

/// Name of an element kind: "Vertex", "Halfedge", "Edge", "Face".
const char* element_kind_name(ElementKind kind);

/// The element kind of a handle type (Vertex, Halfedge, Edge, Face).
template <class H>
constexpr ElementKind element_kind_of() {
  static_assert(std::is_same_v<H, Vertex> || std::is_same_v<H, Halfedge> ||
                    std::is_same_v<H, Edge> || std::is_same_v<H, Face>,
                "not an element handle type");
  if constexpr (std::is_same_v<H, Vertex>)
    return ElementKind::Vertex;
  else if constexpr (std::is_same_v<H, Halfedge>)
    return ElementKind::Halfedge;
  else if constexpr (std::is_same_v<H, Edge>)
    return ElementKind::Edge;
  else
    return ElementKind::Face;
}

/// A selection of mesh elements of one kind: a ChunkedBitset whose chunk layout is the mesh's
/// element count per chunk (vertices_size(), halfedges_size(), edges_size() or faces_size() of
/// each chunk's halfedge mesh, deleted elements included).
///
/// Handle-taking functions are templates over Vertex, Halfedge, Edge and Face; passing a handle
/// of another kind than the selection's throws InvalidArgument, as does a handle whose chunk or
/// index is out of the layout's range (an invalid handle included).
///
/// Vertex selections over a chunked mesh: the bit of a vertex lives at its canonical copy (the
/// owner's, the handle ChunkedMesh returns). Core knows nothing of seam tables, so this class
/// does not keep the other copies in step. TODO(ops): the ops layer keeps seam copies
/// consistent (sync_seam_copies: copy each owner's bit to its copies through the seam exchange
/// by global id, after any op that sets bits by canonical handle or by mask); and counts over
/// a store must not count non-owner copies twice: count_intersection() with a mask of owned
/// elements gives the exact number. The same holds for edges on a chunk border (present in both
/// chunks) and for chunk border halfedges (never canonical). invert() flips every bit of the
/// layout, non-canonical and deleted elements included; intersect the result with a mask of
/// live, owned elements where that matters. An in-memory mesh (one chunk, no seams) needs none
/// of this apart from deleted elements.
class Selection {
 public:
  /// An empty selection of `kind` elements.
  /// @param chunk_sizes  element count of each chunk, as for ChunkedBitset
  Selection(ElementKind kind, std::vector<uint64_t> chunk_sizes)
      : kind_(kind), bits_(std::move(chunk_sizes)) {}
  /// A selection of `kind` elements with the given bits.
  Selection(ElementKind kind, ChunkedBitset bits) : kind_(kind), bits_(std::move(bits)) {}

  ElementKind kind() const { return kind_; }
  /// The underlying bits (for masks, serialization and per-chunk work).
  const ChunkedBitset& bits() const { return bits_; }
  ChunkedBitset& bits() { return bits_; }

  /// Number of selected elements (set bits; see the class comment for seam copies).
  uint64_t n_selected() const { return bits_.count(); }

  /// True if `h` is selected.
  /// @param h  a handle of this selection's kind inside the layout
  template <class H>
  bool is_selected(H h) const {
    check_kind<H>("is_selected");
    return bits_.test(h.chunk(), h.idx());
  }
  /// Select `h` (a handle of this selection's kind inside the layout).
  template <class H>
  void select(H h) {
    check_kind<H>("select");
    bits_.set(h.chunk(), h.idx(), true);
  }
  /// Deselect `h` (a handle of this selection's kind inside the layout).
  template <class H>
  void deselect(H h) {
    check_kind<H>("deselect");
    bits_.set(h.chunk(), h.idx(), false);
  }
  /// Select every handle of `hs` (each of this selection's kind inside the layout; duplicates
  /// allowed). Handles are checked before any is selected, so a bad one changes nothing.
  template <class H>
  void select(const std::vector<H>& hs) {
    check_kind<H>("select");
    for (H h : hs) check_handle(h.chunk(), h.idx());
    for (H h : hs) bits_.set(h.chunk(), h.idx(), true);
  }
  /// Deselect every handle of `hs` (as select(hs)).
  template <class H>
  void deselect(const std::vector<H>& hs) {
    check_kind<H>("deselect");
    for (H h : hs) check_handle(h.chunk(), h.idx());
    for (H h : hs) bits_.set(h.chunk(), h.idx(), false);
  }
  /// Select everything (value true) or nothing (false).
  void select_all(bool value = true) { bits_.fill(value); }
  /// Deselect everything.
  void clear() { bits_.fill(false); }

  /// Flip every element (see the class comment about non-canonical elements).
  void invert() { bits_.invert(); }
  /// this |= other.
  /// @param other  same kind and layout
  /// @throws InvalidArgument on a different kind or layout
  void combine(const Selection& other);
  /// this &= other.
  /// @param other  same kind and layout
  /// @throws InvalidArgument on a different kind or layout
  void intersect(const Selection& other);
  /// this &= ~other.
  /// @param other  same kind and layout
  /// @throws InvalidArgument on a different kind or layout
  void subtract(const Selection& other);

  /// The selected elements as handles, by chunk then local index (ascending handle ids).
  /// H is the selection's handle type, or Handle for untyped handles.
  /// @throws InvalidArgument if H is an element type of another kind
  template <class H = Handle>
  std::vector<H> selected() const {
    if constexpr (!std::is_same_v<H, Handle>) check_kind<H>("selected");
    std::vector<H> out;
    out.reserve(n_selected());
    for (uint32_t c = 0; c < bits_.n_chunks(); ++c)
      bits_.for_each_set(c, [&](uint64_t i) { out.push_back(H(c, uint32_t(i))); });
    return out;
  }

  /// "VertexSelection (27463)", "HalfedgeSelection (n)", "EdgeSelection (n)", "FaceSelection (n)"
  /// with n = n_selected().
  std::string repr() const;

  /// Same kind and same bits.
  bool operator==(const Selection& o) const { return kind_ == o.kind_ && bits_ == o.bits_; }
  bool operator!=(const Selection& o) const { return !(*this == o); }

 private:
  template <class H>
  void check_kind(const char* what) const {
    if (element_kind_of<H>() != kind_) throw_kind_mismatch(what, element_kind_of<H>());
  }
  [[noreturn]] void throw_kind_mismatch(const char* what, ElementKind given) const;
  void check_handle(uint32_t chunk, uint32_t index) const;
  void check_other(const Selection& other, const char* what) const;

  ElementKind kind_;
  ChunkedBitset bits_;
};

}  // namespace meshpipe
