// Out-of-core import. The spatial partition is a kd-tree over face centroids built from a
// uniform sample, as in P. Cignoni, C. Rocchini, C. Montani, R. Scopigno, "External Memory
// Management and Simplification of Huge Meshes", IEEE TVCG 9(4), 2003, and the Nexus
// pipeline (F. Ponchio, "Multiresolution structures for interactive visualization of very
// large 3D datasets", PhD thesis, 2008): faces are routed to leaf buckets on disk, each leaf
// becomes an independent chunk, and vertices shared by several leaves are seam vertices.
//
// Memory. Everything that grows with the input is on disk; what each pass holds in memory is
// charged to the one budget B (ImportOptions::memory_budget):
//   sample  vertex page cache B/4, one batch of face records, the centroid sample (at most
//           B/32)
//   route   vertex page caches B/4 (one per routing thread), vertex-leaf page cache B/8,
//           bucket blocks B/8, batches of face records in flight about B/11
//   build   leaves being built (an estimate per face of the largest leaf; together at most
//           B/2, at least one leaf), chunks kept for the write pass (B/4 at most, and what
//           the leaves being built leave of 3B/4); every chunk's seam records go to a
//           temporary file as soon as it is built
//   match   kept chunks, and the seam records of one range of global ids at a time (as many
//           ranges as needed for a range to fit what the kept chunks leave, B/8 at least); the
//           seam tables found go to a temporary file
//   write   kept chunks, and the chunks being decoded and encoded
// glibc keeps freed blocks in the middle of its heaps resident, so a pass that frees a lot
// would leave RSS at its peak for the next: freed memory is handed back (malloc_trim) between
// passes, and while building whenever RSS climbs towards the budget.
//
// Determinism: the store does not depend on the number of threads or on scheduling. Routing
// threads only compute each face's leaf; faces are appended to the buckets in file order by
// one serial stage. Each chunk is built from its bucket alone; seam records are read back per
// chunk in chunk order; splitting the matching into ranges of global ids gives the tables one
// matching gives (a seam vertex and a border are matched within one range, and each chunk's
// parts are merged in local index order).
#include "ooc/import/importer.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_pipeline.h>
#include <tbb/task_arena.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <tuple>

#include "core/memory.h"
#include "core/mesh_builder.h"
#include "ooc/chunk_cache.h"
#include "ooc/exec.h"
#include "ooc/io/mesh_io.h"
#include "ooc/io/paged_file.h"
#include "ooc/io/publish.h"
#include "ooc/seam_match.h"
#include "ooc/store/chunk_codec.h"
#include "ooc/store/store.h"

namespace fs = std::filesystem;

namespace meshpipe {

namespace {

constexpr uint32_t kMultiBit = 0x80000000u;
/// Leaf of a face dropped while routing (a repeated index, fewer than 3 corners).
constexpr uint32_t kDropped = 0xffffffffu;
constexpr size_t kPage = 64 * 1024;

/// Bytes per face of the largest leaf that building one leaf may take at its peak: the bucket
/// and the index arrays decoded from it (about 120), MeshBuilder's copy of the polygons and
/// build_from_polygons' sort keys and connectivity (about 170), the chunk and its encoding
/// (about 110), rounded up.
constexpr uint64_t kBuildBytesPerFace = 450;
/// Bytes one seam record takes while matching: the record (16 for a vertex, 32 for a border),
/// match_seams' flat copy of it (16, 32), and the seam table entries it yields with vector
/// growth slack (a vertex: 4+8+4+4 and its copy chunks; a border: 2 x 12 for the twins and the
/// table), rounded up.
constexpr uint64_t kVertexMatchBytes = 96;
constexpr uint64_t kBorderMatchBytes = 128;
/// Bins of the histogram of seam records over global ids that the match ranges are cut from.
constexpr uint32_t kMatchBins = 4096;

/// Frees a vector's memory (clear() keeps the capacity).
template <class V>
void release(V& v) {
  V().swap(v);
}

/// A buffered sequential writer of a temporary file.
class SeqWriter {
 public:
  explicit SeqWriter(const std::string& path) : path_(path) {
    f_ = std::fopen(path.c_str(), "wb");
    if (!f_) throw IoError(path + ": cannot create: " + std::strerror(errno));
    std::setvbuf(f_, nullptr, _IOFBF, 4 << 20);
  }
  ~SeqWriter() {
    if (f_) std::fclose(f_);
  }
  void write(const void* p, size_t n) {
    if (n && std::fwrite(p, 1, n, f_) != n)
      throw IoError(path_ + ": write failed at byte " + std::to_string(bytes_) +
                    " (disk full?): " + std::strerror(errno));
    bytes_ += n;
  }
  void close() {
    if (f_ && std::fclose(f_) != 0) {
      f_ = nullptr;
      throw IoError(path_ + ": write failed: " + std::strerror(errno));
    }
    f_ = nullptr;
  }
  uint64_t bytes() const { return bytes_; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::FILE* f_ = nullptr;
  uint64_t bytes_ = 0;
};

/// A read-only file descriptor, closed on destruction.
class ReadFd {
 public:
  explicit ReadFd(const std::string& path) : path_(path) {
    fd_ = ::open(path.c_str(), O_RDONLY);
    if (fd_ < 0) throw IoError(path + ": cannot open: " + std::strerror(errno));
    struct stat st {};
    if (::fstat(fd_, &st) != 0) {
      ::close(fd_);
      throw IoError(path + ": cannot stat: " + std::strerror(errno));
    }
    size_ = static_cast<uint64_t>(st.st_size);
  }
  ~ReadFd() { ::close(fd_); }
  ReadFd(const ReadFd&) = delete;
  ReadFd& operator=(const ReadFd&) = delete;
  void read(uint64_t offset, size_t n, void* dst) const { pread_all(fd_, offset, n, dst, path_); }
  int fd() const { return fd_; }
  uint64_t size() const { return size_; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  int fd_ = -1;
  uint64_t size_ = 0;
};

/// Pass 1: vertex records and face records to temporary files. A vertex record is its
/// position and attribute values (doubles); a face record is its arity (u32), its indices
/// (u32 each when the vertex count is known beforehand to fit, else u64: the face records are
/// written and read three times, and read again from the buckets), its face attribute values,
/// then its corner attribute values grouped by attribute (doubles).
class SpoolSink : public MeshSink {
 public:
  SpoolSink(const std::string& dir) : vfile(dir + "/vertices.bin"), ffile(dir + "/faces.bin") {}
  void begin(const StreamHeader& h) override {
    header = h;
    for (auto& a : h.metadata.vertex_attributes) vcomp += a.components;
    for (auto& a : h.metadata.face_attributes) fcomp += a.components;
    for (auto& a : h.metadata.corner_attributes) ccomp += a.components;
    record_doubles = 3 + vcomp;
    if (h.vertex_count && *h.vertex_count <= 0xffffffffu) index_bytes = 4;
  }
  void vertices(const VertexBatch& b) override {
    // One write per batch: a library call per record costs more than the copy.
    const auto& specs = header.metadata.vertex_attributes;
    buf.resize(b.count * record_doubles * sizeof(double));
    double* out = reinterpret_cast<double*>(buf.data());
    for (size_t i = 0; i < b.count; ++i, out += record_doubles) {
      const double* p = b.positions + 3 * i;
      std::memcpy(out, p, 3 * sizeof(double));
      bbox.add(Vec3(p[0], p[1], p[2]));
      size_t k = 3;
      for (size_t a = 0; a < specs.size(); ++a) {
        const int c = specs[a].components;
        std::memcpy(out + k, b.attributes[a] + c * i, c * sizeof(double));
        k += c;
      }
    }
    vfile.write(buf.data(), buf.size());
    n_vertices += b.count;
    if (progress && !progress()) throw Cancelled();
  }
  void faces(const FaceBatch& b) override {
    const auto& md = header.metadata;
    const uint64_t corners = b.offsets[b.count];
    buf.resize(b.count * (4 + 8 * fcomp) + corners * (index_bytes + 8 * ccomp));
    char* out = buf.data();
    auto put = [&](const void* p, size_t n) {
      std::memcpy(out, p, n);
      out += n;
    };
    for (size_t f = 0; f < b.count; ++f) {
      const uint64_t o = b.offsets[f], k = b.offsets[f + 1] - o;
      const uint32_t arity = static_cast<uint32_t>(k);
      put(&arity, 4);
      if (index_bytes == 8) {
        put(b.indices + o, k * 8);
      } else {
        for (uint64_t c = o; c < o + k; ++c) {
          // Readers check indices against the declared count; this guards the narrowing.
          if (b.indices[c] > 0xffffffffu)
            throw FormatError(header.source, "face " + std::to_string(b.first + f),
                              "vertex index " + std::to_string(b.indices[c]) +
                                  " beyond the declared vertex count");
          const uint32_t v = static_cast<uint32_t>(b.indices[c]);
          put(&v, 4);
        }
      }
      for (size_t a = 0; a < md.face_attributes.size(); ++a) {
        const int c = md.face_attributes[a].components;
        put(b.attributes[a] + c * f, c * sizeof(double));
      }
      for (size_t a = 0; a < md.corner_attributes.size(); ++a) {
        const int c = md.corner_attributes[a].components;
        put(b.corner_attributes[a] + c * o, c * k * sizeof(double));
      }
    }
    ffile.write(buf.data(), buf.size());
    n_faces += b.count;
    if (progress && !progress()) throw Cancelled();
  }
  void end(const ReadStats& s) override {
    stats = s;
    vfile.close();
    ffile.close();
    release(buf);
  }

  StreamHeader header;
  ReadStats stats;
  SeqWriter vfile, ffile;
  size_t vcomp = 0, fcomp = 0, ccomp = 0, record_doubles = 3;
  size_t index_bytes = 8;  ///< of a face record's indices
  uint64_t n_vertices = 0, n_faces = 0;
  BBox bbox;
  std::vector<char> buf;
  std::function<bool()> progress;
};

/// A batch of whole face records of faces.bin (layout: see SpoolSink).
struct FaceBatchBuf {
  size_t index_bytes = 8;       ///< of the records' indices (4 or 8)
  uint64_t first = 0;           ///< file index of its first face
  std::vector<char> bytes;      ///< the records (its size is a capacity: see `start`)
  std::vector<uint64_t> start;  ///< offset of each record in `bytes`, then the end
  std::vector<uint32_t> leaf;   ///< routing: the leaf of each face, kDropped if dropped
  size_t count() const { return start.empty() ? 0 : start.size() - 1; }
  const char* record(size_t i) const { return bytes.data() + start[i]; }
  size_t record_bytes(size_t i) const { return start[i + 1] - start[i]; }
  uint32_t arity(size_t i) const {
    uint32_t a;
    std::memcpy(&a, record(i), 4);
    return a;
  }
  uint64_t index(size_t i, uint32_t corner) const {
    const char* p = record(i) + 4 + index_bytes * corner;
    if (index_bytes == 4) {
      uint32_t v;
      std::memcpy(&v, p, 4);
      return v;
    }
    uint64_t v;
    std::memcpy(&v, p, 8);
    return v;
  }
};

/// Reads faces.bin front to back in batches of whole records, one pread per batch.
class FaceReader {
 public:
  FaceReader(const std::string& path, size_t index_bytes, size_t fcomp, size_t ccomp,
             uint64_t faces)
      : file_(path), index_bytes_(index_bytes), fcomp_(fcomp), ccomp_(ccomp), faces_(faces) {}
  /// Fill `b` with the next records: as many whole ones as fit in `want` bytes, at least one.
  /// @return false (and an empty batch) once every face was read
  bool next(FaceBatchBuf& b, size_t want) {
    b.index_bytes = index_bytes_;
    b.first = done_;
    b.start.clear();
    if (done_ == faces_) return false;
    const uint64_t left = file_.size() - pos_;
    size_t n = static_cast<size_t>(std::min<uint64_t>(want, left));
    if (n < 4) truncated();
    if (b.bytes.size() < n) b.bytes.resize(n);
    file_.read(pos_, n, b.bytes.data());
    uint32_t arity;
    std::memcpy(&arity, b.bytes.data(), 4);
    if (record_size(arity) > n) {  // one record larger than `want`: read just that one
      n = record_size(arity);
      if (n > left) truncated();
      if (b.bytes.size() < n) b.bytes.resize(n);
      file_.read(pos_, n, b.bytes.data());
    }
    size_t at = 0;
    while (done_ < faces_ && at + 4 <= n) {
      std::memcpy(&arity, b.bytes.data() + at, 4);
      const size_t rs = record_size(arity);
      if (at + rs > n) break;
      b.start.push_back(at);
      at += rs;
      ++done_;
    }
    b.start.push_back(at);
    pos_ += at;
    return true;
  }

 private:
  size_t record_size(uint32_t arity) const {
    return 4 + size_t(arity) * (index_bytes_ + 8 * ccomp_) + 8 * fcomp_;
  }
  [[noreturn]] void truncated() const {
    throw IoError(file_.path() + ": temporary file truncated at byte " + std::to_string(pos_) +
                  " (face " + std::to_string(done_) + " of " + std::to_string(faces_) + ")");
  }
  ReadFd file_;
  size_t index_bytes_, fcomp_, ccomp_;
  uint64_t faces_, done_ = 0, pos_ = 0;
};

/// True if the face cannot be built: fewer than 3 corners or a repeated index.
bool is_dropped(const FaceBatchBuf& b, size_t i, std::vector<uint64_t>& tmp) {
  const uint32_t n = b.arity(i);
  if (n < 3) return true;
  tmp.resize(n);
  for (uint32_t k = 0; k < n; ++k) tmp[k] = b.index(i, k);
  if (n <= 8) {
    for (uint32_t x = 0; x < n; ++x)
      for (uint32_t y = x + 1; y < n; ++y)
        if (tmp[x] == tmp[y]) return true;
    return false;
  }
  std::sort(tmp.begin(), tmp.end());
  return std::adjacent_find(tmp.begin(), tmp.end()) != tmp.end();
}

/// Centroid of face `i` of `b`, positions looked up in the vertex records through `pos`.
Eigen::Vector3f centroid(PagedFile& pos, size_t rec, const FaceBatchBuf& b, size_t i) {
  const uint32_t n = b.arity(i);
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  double p[3];
  for (uint32_t k = 0; k < n; ++k) {
    pos.read(b.index(i, k) * rec, sizeof p, p);
    c += Eigen::Vector3d(p[0], p[1], p[2]);
  }
  c /= double(std::max<uint32_t>(1, n));
  return Eigen::Vector3f(c.cast<float>());
}

/// kd-tree over sampled centroids.
struct KdTree {
  std::vector<PartitionNode> nodes;
  uint32_t leaves = 0;

  void build(std::vector<Eigen::Vector3f>& pts, double faces_per_sample, double target) {
    nodes.clear();
    leaves = 0;
    build_node(pts, 0, pts.size(), faces_per_sample, target, 0);
  }
  uint32_t leaf(const Eigen::Vector3f& p) const {
    int32_t n = 0;
    while (nodes[n].chunk < 0)
      n = p[nodes[n].axis] < nodes[n].split ? nodes[n].left : nodes[n].right;
    return static_cast<uint32_t>(nodes[n].chunk);
  }

 private:
  int32_t build_node(std::vector<Eigen::Vector3f>& pts, size_t b, size_t e, double fps,
                     double target, int depth) {
    const int32_t id = static_cast<int32_t>(nodes.size());
    nodes.emplace_back();
    const double est = double(e - b) * fps;
    if (est <= target || e - b < 2 || depth > 60) {
      nodes[id].chunk = static_cast<int32_t>(leaves++);
      return id;
    }
    Eigen::Vector3f lo = pts[b], hi = pts[b];
    for (size_t i = b; i < e; ++i) lo = lo.cwiseMin(pts[i]), hi = hi.cwiseMax(pts[i]);
    int axis = 0;
    Eigen::Vector3f ext = hi - lo;
    if (ext[1] > ext[axis]) axis = 1;
    if (ext[2] > ext[axis]) axis = 2;
    if (!(ext[axis] > 0)) {
      nodes[id].chunk = static_cast<int32_t>(leaves++);
      return id;
    }
    size_t m = b + (e - b) / 2;
    std::nth_element(pts.begin() + b, pts.begin() + m, pts.begin() + e,
                     [axis](const auto& x, const auto& y) { return x[axis] < y[axis]; });
    float split = pts[m][axis];
    // Points equal to the split go right; make sure the left side is not empty.
    size_t mid = std::partition(pts.begin() + b, pts.begin() + e,
                                [&](const auto& x) { return x[axis] < split; }) -
                 pts.begin();
    if (mid == b) {
      nodes[id].chunk = static_cast<int32_t>(leaves++);
      return id;
    }
    nodes[id].axis = axis;
    nodes[id].split = split;
    int32_t l = build_node(pts, b, mid, fps, target, depth + 1);
    int32_t r = build_node(pts, mid, e, fps, target, depth + 1);
    nodes[id].left = l;
    nodes[id].right = r;
    return id;
  }
};

/// Per-leaf buckets of records in one file, written in blocks. Each leaf's block buffer holds
/// at most `block` bytes (a single larger record excepted), so that the buffers take
/// leaves x block bytes, as budgeted. Each block on disk starts with the offset of the leaf's
/// previous block and its own size: memory holds one offset per leaf, not one per block (the
/// number of blocks grows with the input times the number of leaves).
class Buckets {
 public:
  Buckets(const std::string& path, uint32_t n, size_t block)
      : w_(path), buf_(n), last_(n, kNone), counts_(n, 0), block_(block) {}
  void append(uint32_t leaf, const void* p, size_t n, bool is_face) {
    auto& b = buf_[leaf];
    if (!b.empty() && b.size() + n > block_) spill(leaf);
    if (b.capacity() < block_) b.reserve(block_);
    const char* c = static_cast<const char*>(p);
    b.insert(b.end(), c, c + n);
    if (is_face) ++counts_[leaf];
  }
  void finish() {
    for (uint32_t i = 0; i < buf_.size(); ++i) spill(i);
    release(buf_);  // the block buffers are no longer needed: give their memory back
    w_.close();
  }
  /// The records of `leaf`, in the order they were appended, into `out`.
  void read(uint32_t leaf, const ReadFd& file, std::vector<char>& out) const {
    std::vector<std::pair<uint64_t, uint64_t>> blocks;  // (data offset, bytes), last first
    size_t total = 0;
    for (uint64_t at = last_[leaf]; at != kNone;) {
      uint64_t head[2];  // previous block, bytes
      file.read(at, sizeof head, head);
      blocks.emplace_back(at + sizeof head, head[1]);
      total += head[1];
      at = head[0];
    }
    out.resize(total);
    size_t at = 0;
    for (auto it = blocks.rbegin(); it != blocks.rend(); ++it) {
      file.read(it->first, it->second, out.data() + at);
      at += it->second;
    }
  }
  uint64_t faces(uint32_t leaf) const { return counts_[leaf]; }
  uint64_t bytes() const { return w_.bytes(); }
  const std::string& path() const { return w_.path(); }

 private:
  static constexpr uint64_t kNone = ~uint64_t(0);
  void spill(uint32_t leaf) {
    auto& b = buf_[leaf];
    if (b.empty()) return;
    const uint64_t head[2] = {last_[leaf], b.size()};
    last_[leaf] = w_.bytes();
    w_.write(head, sizeof head);
    w_.write(b.data(), b.size());
    b.clear();
  }
  SeqWriter w_;
  std::vector<std::vector<char>> buf_;
  std::vector<uint64_t> last_;  ///< offset of each leaf's last block, kNone if none
  std::vector<uint64_t> counts_;
  size_t block_;
};

/// Objects reused from task to task, one per task running at a time. A pool rather than
/// thread-local storage: over a long pass TBB may run an arena's tasks on more distinct threads
/// than its concurrency, and every thread-local copy would keep its memory.
template <class T>
class Pool {
 public:
  explicit Pool(std::function<std::unique_ptr<T>()> make) : make_(std::move(make)) {}
  class Lease {
   public:
    Lease(Pool* pool, std::unique_ptr<T> item) : pool_(pool), item_(std::move(item)) {}
    Lease(Lease&&) = default;
    ~Lease() {
      if (item_) pool_->give_back(std::move(item_));
    }
    T& operator*() { return *item_; }
    T* operator->() { return item_.get(); }

   private:
    Pool* pool_;
    std::unique_ptr<T> item_;
  };
  Lease take() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!free_.empty()) {
        std::unique_ptr<T> item = std::move(free_.back());
        free_.pop_back();
        return Lease(this, std::move(item));
      }
    }
    return Lease(this, make_());
  }
  /// Drop every pooled object (none may be leased).
  void clear() {
    std::lock_guard<std::mutex> lock(mutex_);
    free_.clear();
  }

 private:
  void give_back(std::unique_ptr<T> item) {
    std::lock_guard<std::mutex> lock(mutex_);
    free_.push_back(std::move(item));
  }
  std::function<std::unique_ptr<T>()> make_;
  std::mutex mutex_;
  std::vector<std::unique_ptr<T>> free_;
};

/// Reads records of sorted ids from a file of fixed-size records, one pread per run of
/// records that share a page.
void gather_records(const ReadFd& file, const std::vector<uint64_t>& ids, size_t rec, char* out,
                    std::vector<char>& page) {
  size_t i = 0;
  while (i < ids.size()) {
    const uint64_t first = ids[i] * rec;
    size_t j = i + 1;
    while (j < ids.size() && ids[j] * rec + rec - first <= kPage) ++j;
    const uint64_t span = ids[j - 1] * rec + rec - first;
    page.resize(span);
    file.read(first, span, page.data());
    for (size_t k = i; k < j; ++k)
      std::memcpy(out + k * rec, page.data() + (ids[k] * rec - first), rec);
    i = j;
  }
}

/// Buffers of one leaf build, kept from leaf to leaf so that building a chunk does not
/// allocate (and fault in) its working arrays again.
struct LeafScratch {
  std::vector<char> data, vrec, page;
  std::vector<uint64_t> offsets, gidx, isolated, ids, lidx;
  std::vector<uint32_t> dense, lflag;
  std::vector<double> fattr, cattr, pos;
  std::vector<std::vector<double>> vattr, fattr_split, cattr_split;
  std::vector<char> blob;
};

/// What the write pass needs to know of a built leaf.
struct LeafSummary {
  BuildReport build;
  uint64_t edges = 0, boundary_edges = 0;
  uint64_t memory_bytes = 0;  ///< of the built chunk
};

// ---------------------------------------------------------------- seam records on disk

/// Appends plain values to a byte buffer.
struct BlobWriter {
  std::vector<char>& out;
  template <class T>
  void put(const T& v) {
    const char* p = reinterpret_cast<const char*>(&v);
    out.insert(out.end(), p, p + sizeof(T));
  }
  template <class T>
  void put_array(const std::vector<T>& v) {
    const char* p = reinterpret_cast<const char*>(v.data());
    out.insert(out.end(), p, p + v.size() * sizeof(T));
  }
};

/// Reads what BlobWriter wrote, checking the bounds.
struct BlobReader {
  const std::vector<char>& blob;
  const std::string& file;
  uint64_t offset;  ///< of the blob in `file`
  uint32_t chunk;   ///< whose records the blob holds
  const char* p = blob.data();
  template <class T>
  T get() {
    T v;
    take(&v, sizeof(T));
    return v;
  }
  template <class T>
  void get_array(std::vector<T>& v, uint64_t n) {
    if (left() / sizeof(T) < n) truncated();  // before allocating what a bad count asks
    v.resize(n);
    take(v.data(), n * sizeof(T));
  }
  void skip(size_t n) {
    if (left() < n) truncated();
    p += n;
  }
  void take(void* dst, size_t n) {
    if (left() < n) truncated();
    std::memcpy(dst, p, n);
    p += n;
  }
  size_t left() const { return size_t(blob.data() + blob.size() - p); }
  [[noreturn]] void truncated() const {
    throw IoError(file + ": temporary record of chunk " + std::to_string(chunk) +
                  " truncated at byte " + std::to_string(offset + (p - blob.data())));
  }
};

/// A chunk's seam records as stored: vertex count, border count, then (local u32, global u64)
/// per vertex and (a u64, b u64, halfedge u32, forward u8) per border. Fields are written one
/// by one: no padding bytes, so the file does not depend on uninitialized memory.
void put_seam_records(const SeamRecords& r, std::vector<char>& out) {
  out.clear();
  BlobWriter w{out};
  w.put<uint64_t>(r.vertices.size());
  w.put<uint64_t>(r.borders.size());
  for (auto& [l, g] : r.vertices) w.put(l), w.put(g);
  for (const SeamBorder& b : r.borders)
    w.put(b.a), w.put(b.b), w.put(b.halfedge), w.put(static_cast<uint8_t>(b.forward));
}

/// The records of `chunk` whose global id (a border: its lower endpoint) is in [lo, hi).
void get_seam_records(const std::vector<char>& blob, const std::string& file, uint64_t offset,
                      uint32_t chunk, uint64_t lo, uint64_t hi, SeamRecords& out) {
  BlobReader r{blob, file, offset, chunk};
  const uint64_t nv = r.get<uint64_t>(), nb = r.get<uint64_t>();
  // The blob must hold exactly the records its counts announce (12 and 21 bytes each).
  if (r.left() / 12 < nv || (r.left() - 12 * nv) % 21 != 0 || (r.left() - 12 * nv) / 21 != nb)
    r.truncated();
  const char* vstart = r.p;
  size_t n_in = 0;
  for (uint64_t i = 0; i < nv; ++i) {
    r.skip(4);
    const uint64_t g = r.get<uint64_t>();
    n_in += g >= lo && g < hi;
  }
  out.vertices.reserve(n_in);  // exact: these are charged to the budget
  r.p = vstart;
  for (uint64_t i = 0; i < nv; ++i) {
    const uint32_t l = r.get<uint32_t>();
    const uint64_t g = r.get<uint64_t>();
    if (g >= lo && g < hi) out.vertices.emplace_back(l, g);
  }
  const char* bstart = r.p;
  n_in = 0;
  for (uint64_t i = 0; i < nb; ++i) {
    const uint64_t a = r.get<uint64_t>();
    r.skip(8 + 4 + 1);
    n_in += a >= lo && a < hi;
  }
  out.borders.reserve(n_in);
  r.p = bstart;
  for (uint64_t i = 0; i < nb; ++i) {
    SeamBorder b;
    b.a = r.get<uint64_t>();
    b.b = r.get<uint64_t>();
    b.halfedge = r.get<uint32_t>();
    b.forward = r.get<uint8_t>() != 0;
    b.chunk = chunk;
    if (b.a >= lo && b.a < hi) out.borders.push_back(b);
  }
}

void put_seam_table(const SeamTable& s, std::vector<char>& out) {
  out.clear();
  BlobWriter w{out};
  w.put<uint64_t>(s.vertex_local.size());
  w.put<uint64_t>(s.copy_chunks.size());
  w.put<uint64_t>(s.border_halfedge.size());
  w.put_array(s.vertex_local);
  w.put_array(s.vertex_global);
  w.put_array(s.vertex_owner);
  w.put_array(s.copy_offsets);
  w.put_array(s.copy_chunks);
  w.put_array(s.border_halfedge);
  w.put_array(s.twin_chunk);
  w.put_array(s.twin_halfedge);
}

SeamTable get_seam_table(const std::vector<char>& blob, const std::string& file, uint64_t offset,
                         uint32_t chunk) {
  BlobReader r{blob, file, offset, chunk};
  const uint64_t n = r.get<uint64_t>(), nc = r.get<uint64_t>(), nb = r.get<uint64_t>();
  SeamTable s;
  r.get_array(s.vertex_local, n);
  r.get_array(s.vertex_global, n);
  r.get_array(s.vertex_owner, n);
  r.get_array(s.copy_offsets, n + 1);
  r.get_array(s.copy_chunks, nc);
  r.get_array(s.border_halfedge, nb);
  r.get_array(s.twin_chunk, nb);
  r.get_array(s.twin_halfedge, nb);
  return s;
}

/// One chunk's seam table from its parts (one per match range): seam vertices in local index
/// order, borders in halfedge order, as one matching over every range would give them.
SeamTable merge_seam_tables(std::vector<SeamTable>& parts) {
  if (parts.empty()) return SeamTable();
  if (parts.size() == 1) return std::move(parts[0]);
  std::vector<std::tuple<uint32_t, uint32_t, uint32_t>> order;  // local, part, index
  std::vector<std::array<uint32_t, 3>> borders;                 // halfedge, chunk, twin
  for (uint32_t p = 0; p < parts.size(); ++p) {
    const SeamTable& s = parts[p];
    for (uint32_t i = 0; i < s.vertex_local.size(); ++i)
      order.emplace_back(s.vertex_local[i], p, i);
    for (size_t i = 0; i < s.border_halfedge.size(); ++i)
      borders.push_back({s.border_halfedge[i], s.twin_chunk[i], s.twin_halfedge[i]});
  }
  std::sort(order.begin(), order.end());
  std::sort(borders.begin(), borders.end());
  SeamTable t;
  t.vertex_local.reserve(order.size());
  t.vertex_global.reserve(order.size());
  t.vertex_owner.reserve(order.size());
  t.copy_offsets.reserve(order.size() + 1);
  for (auto& [l, p, i] : order) t.append_vertex(l, parts[p], i);
  for (auto& b : borders) {
    t.border_halfedge.push_back(b[0]);
    t.twin_chunk.push_back(b[1]);
    t.twin_halfedge.push_back(b[2]);
  }
  return t;
}

/// One import: the passes one after the other (run() reads like their list), each a method
/// that leaves what the next ones need in the members.
class Import {
 public:
  Import(const std::string& input, const std::string& store_path, const ImportOptions& opt)
      : input(input), store_path(store_path), opt(opt) {
    if (fs::exists(store_path))
      throw InvalidArgument(store_path + ": exists already; choose a new store name");
    remove_stale_partials(store_path);  // what killed imports into this name left behind
    // The store is built under a partial name and renamed into place once committed: a killed
    // import leaves no store that looks finished (nor one that blocks the next import).
    partial_store = partial_path(store_path);
    budget = opt.memory_budget ? opt.memory_budget : default_memory_budget();
    rss_at_start = current_rss_bytes();
    chunk_faces = std::max<uint32_t>(opt.chunk_faces, 64);
    partial_tmp = opt.tmp_dir.empty() ? partial_path(store_path, "import-tmp") : "";
    tmp = opt.tmp_dir.empty() ? partial_tmp : opt.tmp_dir;
    static std::atomic<uint64_t> import_counter{0};
    tmp +=
        "/meshpipe-import-" + std::to_string(::getpid()) + "-" + std::to_string(import_counter++);
    hw = max_threads();
  }

  ImportReport run() {
    try {
      fs::create_directories(tmp);
      spool_input();
      lap("spool");
      partition();
      lap("sample");
      route();
      lap("route");
      build_chunks();
      lap("build");
      match_seams();
      lap("match");
      write_chunks();
      lap("write");
      store->commit();
      publish(partial_store, store_path);
      created_store = false;  // published: from here on, an error must not remove it
      rep.temp_bytes = temp_bytes;
      std::error_code ec;
      fs::remove_all(tmp, ec);
      if (!partial_tmp.empty()) fs::remove_all(partial_tmp, ec);
      if (opt.progress) opt.progress(1.0);
    } catch (...) {
      std::error_code ec;
      fs::remove_all(tmp, ec);
      if (!partial_tmp.empty()) fs::remove_all(partial_tmp, ec);
      if (created_store) fs::remove_all(partial_store, ec);
      throw;
    }
    rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    rep.peak_rss_bytes = peak_rss_bytes();
    return rep;
  }

 private:
  /// Pass 1: the reader streams vertex and face records into temporary files.
  void spool_input();
  /// Pass 2: a uniform sample of face centroids builds the kd-tree of the chunks.
  void partition();
  /// Pass 3: every face to its leaf's bucket; each vertex's first leaf and whether another
  /// uses it (a seam vertex); unreferenced vertices to the leaf containing them.
  void route();
  /// Pass 4: each leaf built into a chunk, in parallel within the budget; its seam records
  /// written out; the chunk kept for the write pass or spilled encoded.
  void build_chunks();
  /// Pass 5: seam vertex copies and border twins matched, one range of global ids at a time.
  void match_seams();
  /// Pass 6: the seam tables attached and the chunks written; the manifest filled.
  void write_chunks();
  /// Builds leaf `c` from its bucket into a chunk; fills its summary and its seam records.
  std::unique_ptr<Chunk> build_leaf(uint32_t c, LeafScratch& s, LeafSummary& summary,
                                    SeamRecords& seam);

  void report(double f) {
    if (opt.progress && !opt.progress(std::min(1.0, f))) throw Cancelled();
  }
  /// Ends a pass: what it freed goes back (it is not there for the next one otherwise).
  void lap(const char* name) {
    release_free_memory();
    const auto now = std::chrono::steady_clock::now();
    rep.pass_seconds.emplace_back(name, std::chrono::duration<double>(now - lap_start).count());
    lap_start = now;
  }
  /// One more leaf done in a parallel pass spanning [base, base + span] of the progress.
  void tick(double base, double span) {
    const uint64_t d = ++done;
    std::lock_guard<std::mutex> lock(progress_mutex);
    if (opt.progress && !opt.progress(base + span * double(d) / double(L))) cancel = true;
  }

  // the run
  const std::string input, store_path;
  const ImportOptions& opt;
  const std::chrono::steady_clock::time_point t0 = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point lap_start = t0;
  std::string partial_store, partial_tmp, tmp;
  uint64_t budget = 0, rss_at_start = 0;
  uint32_t chunk_faces = 0;
  int hw = 1;
  ImportReport rep;
  bool created_store = false;
  uint64_t temp_bytes = 0;
  // spool
  std::unique_ptr<SpoolSink> spool;
  StreamHeader header;
  uint64_t nv = 0, nf = 0;
  size_t rec = 0, fcomp = 0, ccomp = 0, ib = 0;
  std::string vpath, fpath;
  int route_threads = 1, tokens = 2;
  size_t batch_bytes = 0;
  // partition
  KdTree tree;
  uint32_t L = 0;
  // route
  std::string lpath;
  std::unique_ptr<Buckets> buckets;
  // build
  std::unique_ptr<Store> store;
  std::unique_ptr<ReadFd> vfile, lfile, bfile;
  int conc = 1;
  std::unique_ptr<tbb::task_arena> arena;
  std::vector<LeafSummary> summaries;
  std::vector<std::unique_ptr<Chunk>> kept;
  std::atomic<uint64_t> kept_bytes{0}, done{0};
  std::unique_ptr<SeqWriter> spill, records;
  std::vector<std::pair<uint64_t, uint64_t>> spill_at, records_at;
  uint64_t bin_width = 1;
  std::vector<uint64_t> match_cost;
  std::mutex progress_mutex;
  std::atomic<bool> cancel{false};
  // match
  std::unique_ptr<SeqWriter> tables;
  std::vector<std::vector<std::pair<uint64_t, uint64_t>>> tables_at;
  uint64_t distinct_seam = 0, matched = 0;
};

void Import::spool_input() {
  spool = std::make_unique<SpoolSink>(tmp);
  {
    ReadOptions ro = opt.read;
    ro.progress = [&](double f) {
      report(0.3 * f);
      return true;
    };
    rep.read = read_stream(input, *spool, ro);
  }
  header = spool->header;
  nv = spool->n_vertices;
  nf = spool->n_faces;
  rep.input_vertices = nv;
  rep.input_faces = nf;
  rec = spool->record_doubles * sizeof(double);
  fcomp = spool->fcomp;
  ccomp = spool->ccomp;
  ib = spool->index_bytes;
  vpath = tmp + "/vertices.bin";
  fpath = tmp + "/faces.bin";
  temp_bytes = spool->vfile.bytes() + spool->ffile.bytes();
  // Face records are read in batches of this many bytes; routing has `tokens` in flight.
  route_threads = hw;
  tokens = 2 * route_threads;
  batch_bytes =
      static_cast<size_t>(std::clamp<uint64_t>(budget / 16 / tokens, 256 << 10, 16 << 20));
}

void Import::partition() {
  {
    const uint64_t expected_leaves = std::max<uint64_t>(1, (nf + chunk_faces - 1) / chunk_faces);
    uint64_t want = std::min<uint64_t>(nf, std::max<uint64_t>(4096, 256 * expected_leaves));
    // The sample grows with the input: it may take B/32 (which caps it only beyond about
    // a billion faces at a 1 GiB budget).
    want = std::min<uint64_t>(want, std::max<uint64_t>(4096, budget / 32 / 12));
    const uint64_t step = std::max<uint64_t>(1, want ? nf / want : 1);
    std::vector<Eigen::Vector3f> sample;
    sample.reserve(nf / step + 1);
    PagedFile pos(vpath, kPage, std::max<uint64_t>(kPage, budget / 4), false);
    FaceReader fr(fpath, ib, fcomp, ccomp, nf);
    FaceBatchBuf b;
    while (fr.next(b, batch_bytes)) {
      for (uint64_t i = (b.first + step - 1) / step * step; i < b.first + b.count(); i += step)
        sample.push_back(centroid(pos, rec, b, i - b.first));
      report(0.3 + 0.05 * double(b.first + b.count()) / double(nf));
    }
    if (sample.empty()) sample.push_back(Eigen::Vector3f::Zero());
    tree.build(sample, double(nf) / double(sample.size()), double(chunk_faces));
  }
  L = tree.leaves;
}

void Import::route() {
  // A pipeline: read a batch of face records (serial), find each face's leaf (parallel, each
  // task with its own vertex page cache), then mark the vertices' leaves and append the
  // faces to their buckets in file order (serial), which keeps the buckets independent of
  // scheduling.
  lpath = tmp + "/vertex_leaf.bin";
  // Blocks of B/8 in all; small ones only for many leaves (billions of faces).
  const size_t block = std::clamp<size_t>(budget / 8 / L, 1024, 1 << 20);
  buckets = std::make_unique<Buckets>(tmp + "/buckets->bin", L, block);
  {
    tbb::task_arena route_arena(route_threads);
    Pool<PagedFile> pos_caches([&] {
      return std::make_unique<PagedFile>(
          vpath, kPage, std::max<uint64_t>(kPage, budget / 4 / route_threads), false);
    });
    PagedFile leafs(lpath, kPage, std::max<uint64_t>(kPage, budget / 8), true);
    FaceReader fr(fpath, ib, fcomp, ccomp, nf);
    // Batch slots, used round robin: the last stage is serial in order, so when batch
    // k + tokens enters, batch k has left the pipeline.
    std::vector<FaceBatchBuf> slots(tokens);
    uint64_t next_slot = 0;
    auto read_batch = [&](tbb::flow_control& fc) -> FaceBatchBuf* {
      FaceBatchBuf* b = &slots[next_slot++ % slots.size()];
      if (!fr.next(*b, batch_bytes)) {
        fc.stop();
        return nullptr;
      }
      return b;
    };
    auto find_leaves = [&](FaceBatchBuf* b) {
      auto pos = pos_caches.take();
      std::vector<uint64_t> tmp_idx;
      b->leaf.resize(b->count());
      for (size_t i = 0; i < b->count(); ++i)
        b->leaf[i] = is_dropped(*b, i, tmp_idx) ? kDropped : tree.leaf(centroid(*pos, rec, *b, i));
      return b;
    };
    auto append_faces = [&](FaceBatchBuf* b) {
      for (size_t i = 0; i < b->count(); ++i) {
        const uint32_t leaf = b->leaf[i];
        // A dropped face marks no vertex as used by its leaf.
        if (leaf == kDropped) {
          ++rep.degenerate_faces;
          continue;
        }
        const uint32_t n = b->arity(i);
        for (uint32_t k = 0; k < n; ++k) {
          const uint64_t v = b->index(i, k);
          uint32_t e;
          leafs.read(v * 4, 4, &e);
          if (e == 0) {
            e = leaf + 1;
            leafs.write(v * 4, 4, &e);
          } else if ((e & ~kMultiBit) != leaf + 1 && !(e & kMultiBit)) {
            e |= kMultiBit;
            leafs.write(v * 4, 4, &e);
          }
        }
        buckets->append(leaf, b->record(i), b->record_bytes(i), true);
      }
      report(0.35 + 0.2 * double(b->first + b->count()) / double(std::max<uint64_t>(1, nf)));
    };
    using tbb::filter_mode;
    route_arena.execute([&] {
      tbb::parallel_pipeline(
          tokens,
          tbb::make_filter<void, FaceBatchBuf*>(filter_mode::serial_in_order, read_batch) &
              tbb::make_filter<FaceBatchBuf*, FaceBatchBuf*>(filter_mode::parallel, find_leaves) &
              tbb::make_filter<FaceBatchBuf*, void>(filter_mode::serial_in_order, append_faces));
    });
    release(slots);
    pos_caches.clear();
    // Unreferenced vertices go to the leaf that contains them.
    ReadFd vr(vpath);
    std::vector<char> vbuf;
    const uint64_t per_read = std::max<uint64_t>(1, batch_bytes / rec);
    for (uint64_t v0 = 0; v0 < nv; v0 += per_read) {
      const uint64_t n = std::min(per_read, nv - v0);
      vbuf.resize(n * rec);
      vr.read(v0 * rec, n * rec, vbuf.data());
      for (uint64_t k = 0; k < n; ++k) {
        const uint64_t v = v0 + k;
        uint32_t e;
        leafs.read(v * 4, 4, &e);
        if (e != 0) continue;
        double p[3];
        std::memcpy(p, vbuf.data() + k * rec, sizeof p);
        const uint32_t leaf = tree.leaf(Eigen::Vector3f(float(p[0]), float(p[1]), float(p[2])));
        char r[12];
        const uint32_t zero = 0;
        std::memcpy(r, &zero, 4);
        std::memcpy(r + 4, &v, 8);
        buckets->append(leaf, r, sizeof r, false);
      }
    }
    leafs.flush();
  }
  // The paged file only holds pages that were written: give it one word per vertex.
  fs::resize_file(lpath, nv * 4);
  buckets->finish();
  temp_bytes += buckets->bytes() + nv * 4;
  fs::remove(fpath);  // routed: the face spool is no longer needed
}

std::unique_ptr<Chunk> Import::build_leaf(uint32_t c, LeafScratch& s, LeafSummary& summary,
                                          SeamRecords& seam) {
  buckets->read(c, *bfile, s.data);
  s.offsets.assign(1, 0);
  s.gidx.clear(), s.isolated.clear(), s.fattr.clear(), s.cattr.clear();
  size_t at = 0;
  while (at < s.data.size()) {
    uint32_t arity;
    std::memcpy(&arity, s.data.data() + at, 4);
    at += 4;
    if (arity == 0) {
      uint64_t v;
      std::memcpy(&v, s.data.data() + at, 8);
      at += 8;
      s.isolated.push_back(v);
      continue;
    }
    const size_t base = s.gidx.size();
    s.gidx.resize(base + arity);
    if (ib == 8) {
      std::memcpy(s.gidx.data() + base, s.data.data() + at, arity * 8);
    } else {
      for (uint32_t k = 0; k < arity; ++k) {
        uint32_t v;
        std::memcpy(&v, s.data.data() + at + 4 * k, 4);
        s.gidx[base + k] = v;
      }
    }
    at += arity * ib;
    s.offsets.push_back(s.gidx.size());
    const size_t fb = s.fattr.size(), cb = s.cattr.size();
    s.fattr.resize(fb + fcomp);
    if (fcomp) std::memcpy(s.fattr.data() + fb, s.data.data() + at, fcomp * 8);
    at += fcomp * 8;
    s.cattr.resize(cb + ccomp * arity);
    if (ccomp) std::memcpy(s.cattr.data() + cb, s.data.data() + at, ccomp * arity * 8);
    at += ccomp * arity * 8;
  }
  // Distinct vertex ids in ascending order, and each corner's local index. Ids of a chunk
  // are usually close together: then a dense table over their range replaces sorting.
  std::vector<uint64_t>& ids = s.ids;
  ids.clear();
  s.lidx.resize(s.gidx.size());
  uint64_t lo = ~uint64_t(0), hi = 0;
  for (uint64_t g : s.gidx) lo = std::min(lo, g), hi = std::max(hi, g);
  for (uint64_t g : s.isolated) lo = std::min(lo, g), hi = std::max(hi, g);
  const size_t n_refs = s.gidx.size() + s.isolated.size();
  if (n_refs > 0 && hi - lo < 16 * uint64_t(n_refs) + 1024) {
    s.dense.assign(hi - lo + 1, 0);
    for (uint64_t g : s.gidx) s.dense[g - lo] = 1;
    for (uint64_t g : s.isolated) s.dense[g - lo] = 1;
    for (uint64_t k = 0; k < s.dense.size(); ++k)
      if (s.dense[k]) {
        s.dense[k] = static_cast<uint32_t>(ids.size());
        ids.push_back(lo + k);
      }
    for (size_t i = 0; i < s.gidx.size(); ++i) s.lidx[i] = s.dense[s.gidx[i] - lo];
  } else {
    ids.assign(s.gidx.begin(), s.gidx.end());
    ids.insert(ids.end(), s.isolated.begin(), s.isolated.end());
    std::sort(ids.begin(), ids.end());
    ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
    for (size_t i = 0; i < s.gidx.size(); ++i)
      s.lidx[i] = std::lower_bound(ids.begin(), ids.end(), s.gidx[i]) - ids.begin();
  }
  s.vrec.resize(ids.size() * rec);
  gather_records(*vfile, ids, rec, s.vrec.data(), s.page);
  s.lflag.resize(ids.size());
  gather_records(*lfile, ids, 4, reinterpret_cast<char*>(s.lflag.data()), s.page);

  auto chunk = std::make_unique<Chunk>(c);
  MeshBuilder mb(chunk->mesh);
  StreamHeader h = header;
  h.vertex_count = ids.size();
  h.face_count = s.offsets.size() - 1;
  mb.begin(h);
  {
    VertexBatch vb;
    vb.count = ids.size();
    s.pos.resize(3 * ids.size());
    s.vattr.resize(header.metadata.vertex_attributes.size());
    const double* r = reinterpret_cast<const double*>(s.vrec.data());
    for (size_t i = 0; i < ids.size(); ++i)
      std::memcpy(&s.pos[3 * i], r + i * spool->record_doubles, 24);
    size_t k = 3;
    for (size_t a = 0; a < s.vattr.size(); ++a) {
      const int cc = header.metadata.vertex_attributes[a].components;
      s.vattr[a].resize(cc * ids.size());
      for (size_t i = 0; i < ids.size(); ++i)
        std::memcpy(&s.vattr[a][cc * i], r + i * spool->record_doubles + k, cc * 8);
      k += cc;
      vb.attributes.push_back(s.vattr[a].data());
    }
    vb.positions = s.pos.data();
    mb.vertices(vb);
  }
  {
    FaceBatch fb;
    fb.count = s.offsets.size() - 1;
    fb.offsets = s.offsets.data();
    fb.indices = s.lidx.data();
    size_t k = 0;
    s.fattr_split.resize(header.metadata.face_attributes.size());
    for (size_t a = 0; a < s.fattr_split.size(); ++a) {
      const int cc = header.metadata.face_attributes[a].components;
      s.fattr_split[a].resize(cc * fb.count);
      for (size_t f = 0; f < fb.count; ++f)
        std::memcpy(&s.fattr_split[a][cc * f], &s.fattr[f * fcomp + k], cc * 8);
      k += cc;
      fb.attributes.push_back(s.fattr_split[a].data());
    }
    k = 0;
    s.cattr_split.resize(header.metadata.corner_attributes.size());
    const uint64_t corners = s.offsets.back();
    for (size_t a = 0; a < s.cattr_split.size(); ++a) {
      const int cc = header.metadata.corner_attributes[a].components;
      s.cattr_split[a].resize(cc * corners);
      for (size_t f = 0; f < fb.count; ++f) {
        const uint64_t o = s.offsets[f], n = s.offsets[f + 1] - o;
        // cattr holds, per face, ccomp values per corner grouped by attribute.
        const double* src = &s.cattr[o * ccomp];
        for (uint64_t i = 0; i < n; ++i)
          std::memcpy(&s.cattr_split[a][cc * (o + i)], src + k * n + cc * i, cc * 8);
      }
      k += cc;
      fb.corner_attributes.push_back(s.cattr_split[a].data());
    }
    mb.faces(fb);
  }
  {
    std::vector<uint8_t> keep(ids.size());
    for (size_t i = 0; i < ids.size(); ++i) keep[i] = (s.lflag[i] & kMultiBit) ? 1 : 0;
    mb.set_keep_fans(std::move(keep));
  }
  mb.end(ReadStats{});
  HalfedgeMesh& m = chunk->mesh;
  chunk->global_ids.resize(m.vertices_size());
  for (uint32_t i = 0; i < m.vertices_size(); ++i)
    chunk->global_ids[i] = i < ids.size() ? ids[i] : local_global_id(c, i);
  summary.build = mb.report();
  summary.edges = m.n_edges();
  for (Edge e : m.edges()) summary.boundary_edges += m.is_boundary(e);
  seam = collect_seam_records(
      *chunk, [&](uint32_t v) { return v < ids.size() && (s.lflag[v] & kMultiBit); });
  summary.memory_bytes = chunk->memory_bytes();
  return chunk;
}

void Import::build_chunks() {
  store = std::make_unique<Store>(Store::create(partial_store));
  created_store = true;
  vfile = std::make_unique<ReadFd>(vpath);
  lfile = std::make_unique<ReadFd>(lpath);
  bfile = std::make_unique<ReadFd>(buckets->path());
  // Leaves built at once: as many as fit half the budget (at least one), each charged
  // kBuildBytesPerFace for the faces of the largest leaf.
  uint64_t max_leaf_faces = 1;
  for (uint32_t c = 0; c < L; ++c) max_leaf_faces = std::max(max_leaf_faces, buckets->faces(c));
  const uint64_t leaf_bytes = max_leaf_faces * kBuildBytesPerFace;
  conc = static_cast<int>(std::clamp<uint64_t>(budget / 2 / leaf_bytes, 1, hw));
  // Chunks built now are kept for the write pass while they fit a quarter of the budget, and
  // what the leaves being built leave of three quarters (the last quarter: buffers, and the
  // least room a match range gets); the others are spilled (encoded) to disk rather than
  // built again. Keeping more saves little: spilling costs an encoding and a decoding, a
  // fraction of a chunk's build.
  const uint64_t kept_room = budget - budget / 4, building = uint64_t(conc) * leaf_bytes;
  const uint64_t kept_limit = std::min(budget / 4, kept_room > building ? kept_room - building : 0);
  // RSS above which freed memory is handed back after a leaf: the charged working set stays
  // below it, so RSS above it is freed memory that glibc keeps. Not lower: handing memory
  // back costs page faults when the next leaf allocates it again. (What the process held
  // before the import, its code and libraries included, is not the budget's.)
  const uint64_t trim_above = rss_at_start + budget - budget / 16;
  arena = std::make_unique<tbb::task_arena>(conc);
  summaries.resize(L);
  kept.resize(L);
  spill = std::make_unique<SeqWriter>(tmp + "/spill.bin");
  records = std::make_unique<SeqWriter>(tmp + "/seam_records.bin");
  std::mutex spill_mutex, records_mutex;
  spill_at.assign(L, {0, 0});
  records_at.assign(L, {0, 0});
  // Match cost of the seam records per bin of global ids, to cut the match ranges.
  bin_width = std::max<uint64_t>(1, (nv + kMatchBins - 1) / kMatchBins);
  match_cost.assign(kMatchBins, 0);
  Pool<LeafScratch> scratch([] { return std::make_unique<LeafScratch>(); });
  arena->execute([&] {
    tbb::parallel_for(uint32_t(0), L, [&](uint32_t c) {
      if (cancel) return;
      auto s = scratch.take();
      SeamRecords seam;
      auto chunk = build_leaf(c, *s, summaries[c], seam);
      put_seam_records(seam, s->blob);
      {
        std::lock_guard<std::mutex> lock(records_mutex);
        records_at[c] = {records->bytes(), s->blob.size()};
        records->write(s->blob.data(), s->blob.size());
        auto bin = [&](uint64_t g) { return std::min<uint64_t>(g / bin_width, kMatchBins - 1); };
        for (auto& v : seam.vertices) match_cost[bin(v.second)] += kVertexMatchBytes;
        for (auto& b : seam.borders) match_cost[bin(b.a)] += kBorderMatchBytes;
      }
      release(seam.vertices);
      release(seam.borders);
      const uint64_t b = summaries[c].memory_bytes;
      if (kept_bytes.fetch_add(b) + b <= kept_limit) {
        kept[c] = std::move(chunk);
      } else {
        kept_bytes.fetch_sub(b);
        // Spill the built chunk (encoded, compressed) instead of building it again.
        std::vector<uint8_t> bytes = encode_chunk(*chunk);
        chunk.reset();
        std::lock_guard<std::mutex> lock(spill_mutex);
        spill_at[c] = {spill->bytes(), bytes.size()};
        spill->write(bytes.data(), bytes.size());
      }
      if (current_rss_bytes() > trim_above) release_free_memory();
      tick(0.55, 0.2);
    });
  });
  if (cancel) throw Cancelled();
  scratch.clear();
  spill->close();
  records->close();
  temp_bytes += spill->bytes() + records->bytes();
}

void Import::match_seams() {
  // A range holds the records whose global id (a border: its lower endpoint) falls in it:
  // every copy of a seam vertex and every record of a border is in the same range, so each
  // range is matched alone. Ranges are cut from the histogram so that each one's match
  // fits what the kept chunks leave of the budget (less an eighth for buffers).
  const uint64_t match_avail = budget - budget / 8;
  const uint64_t match_room =
      std::max<uint64_t>(budget / 8, kept_bytes < match_avail ? match_avail - kept_bytes : 0);
  std::vector<std::pair<uint64_t, uint64_t>> ranges;  // [lo, hi) of global ids
  {
    uint64_t lo = 0, cost = 0;
    for (uint32_t k = 0; k < kMatchBins; ++k) {
      if (cost > 0 && cost + match_cost[k] > match_room) {
        ranges.emplace_back(lo, k * bin_width);
        lo = k * bin_width;
        cost = 0;
      }
      cost += match_cost[k];
    }
    ranges.emplace_back(lo, ~uint64_t(0));
  }
  rep.match_ranges = ranges.size();
  SeamMatchStats match_stats;
  tables = std::make_unique<SeqWriter>(tmp + "/seam_tables.bin");
  tables_at.assign(L, {});
  {
    const ReadFd rfile(records->path());
    std::vector<char> blob;
    for (auto [lo, hi] : ranges) {
      std::vector<SeamRecords> part(L);
      for (uint32_t c = 0; c < L; ++c) {
        blob.resize(records_at[c].second);
        rfile.read(records_at[c].first, blob.size(), blob.data());
        get_seam_records(blob, rfile.path(), records_at[c].first, c, lo, hi, part[c]);
      }
      SeamMatchStats st;
      std::vector<SeamTable> seams = meshpipe::match_seams(part, &st);
      release(part);
      match_stats.seam_vertices += st.seam_vertices;
      match_stats.matched_borders += st.matched_borders;
      match_stats.unmatched_borders += st.unmatched_borders;
      for (uint32_t c = 0; c < L; ++c) {
        if (seams[c].n_seam_vertices() == 0 && seams[c].n_border_halfedges() == 0) continue;
        put_seam_table(seams[c], blob);
        tables_at[c].emplace_back(tables->bytes(), blob.size());
        tables->write(blob.data(), blob.size());
        release(seams[c].vertex_local);  // as we go: these add up over thousands of chunks
        release(seams[c].vertex_global);
        release(seams[c].vertex_owner);
        release(seams[c].copy_offsets);
        release(seams[c].copy_chunks);
        release(seams[c].border_halfedge);
        release(seams[c].twin_chunk);
        release(seams[c].twin_halfedge);
      }
      release_free_memory();
    }
  }
  tables->close();
  temp_bytes += tables->bytes();
  rep.unmatched_borders = match_stats.unmatched_borders;
  distinct_seam = match_stats.seam_vertices;
  matched = match_stats.matched_borders;
}

void Import::write_chunks() {
  const ReadFd sfile(spill->path()), tfile(tables->path());
  Manifest& man = store->staged();
  man.chunks.resize(L);
  for (uint32_t c = 0; c < L; ++c) man.chunks[c].id = c;
  done = 0;
  std::atomic<uint64_t> sum_edges{0}, sum_boundary{0}, owned_v{0}, faces{0};
  std::mutex minmax;
  rep.min_chunk_faces = ~uint64_t(0);
  arena->execute([&] {
    tbb::parallel_for(uint32_t(0), L, [&](uint32_t c) {
      if (cancel) return;
      std::unique_ptr<Chunk> chunk;
      if (kept[c]) {
        chunk = std::move(kept[c]);
      } else {
        std::vector<uint8_t> bytes(spill_at[c].second);
        sfile.read(spill_at[c].first, bytes.size(), bytes.data());
        chunk = std::make_unique<Chunk>(decode_chunk(std::move(bytes), sfile.path(), c));
      }
      {
        std::vector<SeamTable> parts;
        std::vector<char> blob;
        for (auto [at, n] : tables_at[c]) {
          blob.resize(n);
          tfile.read(at, n, blob.data());
          parts.push_back(get_seam_table(blob, tfile.path(), at, c));
        }
        chunk->seams = merge_seam_tables(parts);
      }
      ChunkInfo info = store->write_chunk(*chunk);
      uint64_t own = 0;
      for (Vertex v : chunk->mesh.vertices()) own += chunk->owns(v);
      owned_v += own;
      faces += chunk->mesh.n_faces();
      sum_edges += summaries[c].edges;
      sum_boundary += summaries[c].boundary_edges;
      {
        std::lock_guard<std::mutex> lock(minmax);
        rep.min_chunk_faces = std::min<uint64_t>(rep.min_chunk_faces, chunk->mesh.n_faces());
        rep.max_chunk_faces = std::max<uint64_t>(rep.max_chunk_faces, chunk->mesh.n_faces());
        rep.bytes_on_disk += info.file_bytes;
        rep.raw_bytes += info.raw_bytes;
      }
      tick(0.75, 0.24);
    });
  });
  if (cancel) throw Cancelled();

  for (auto& s : summaries) {
    rep.degenerate_faces += s.build.degenerate_faces;  // none left after routing
    rep.nonmanifold_edges += s.build.nonmanifold_edges;
    rep.split_vertices += s.build.split_vertices;
  }
  rep.chunks = L;
  rep.vertices = owned_v;
  rep.faces = faces;
  rep.seam_vertices = distinct_seam;
  rep.border_edges = matched;
  rep.edges = sum_edges - matched;
  rep.boundary_edges = sum_boundary - 2 * matched;
  if (L == 0) rep.min_chunk_faces = 0;

  man.precision = header.precision;
  man.bbox = spool->bbox;
  man.vertices = rep.vertices;
  man.faces = rep.faces;
  man.edges = rep.edges;
  man.boundary_edges = rep.boundary_edges;
  man.seam_vertices = rep.seam_vertices;
  man.source = header.metadata;
  man.partition = tree.nodes;
  man.import_report = {{"input_vertices", nv},
                       {"input_faces", nf},
                       {"degenerate_faces", rep.degenerate_faces},
                       {"nonmanifold_edges", rep.nonmanifold_edges},
                       {"split_vertices", rep.split_vertices},
                       {"unmatched_borders", rep.unmatched_borders},
                       {"skipped_faces", rep.read.skipped_faces},
                       {"skipped_vertices", rep.read.skipped_vertices}};
  if (L > 0) {
    Chunk first = store->read_chunk(0);
    auto add = [&](ElementKind k, const std::vector<std::string>& names,
                   const PropertyContainer& pc) {
      for (auto& n : names) man.properties.push_back({k, n, pc.find(n)->type()});
    };
    const HalfedgeMesh& m = first.mesh;
    add(ElementKind::Vertex, m.vertex_properties(), m.vertex_property_container());
    add(ElementKind::Halfedge, m.halfedge_properties(), m.halfedge_property_container());
    add(ElementKind::Edge, m.edge_properties(), m.edge_property_container());
    add(ElementKind::Face, m.face_properties(), m.face_property_container());
  }
}

}  // namespace

ImportReport import_mesh(const std::string& input, const std::string& store_path,
                         const ImportOptions& opt) {
  return Import(input, store_path, opt).run();
}

}  // namespace meshpipe
