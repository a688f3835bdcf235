// What the passes of the import (ooc/import/*.cpp) share: the temporary files, the spool
// sink, the kd-tree, the buckets, the seam record formats, and Import, the object that runs
// the passes (importer.cpp drives it; each pass is a method in a file of its own). Internal to
// ooc/import: nothing outside includes it.
#pragma once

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
#include "ooc/import/importer.h"
#include "ooc/io/mesh_io.h"
#include "ooc/io/paged_file.h"
#include "ooc/io/publish.h"
#include "ooc/seam_match.h"
#include "ooc/store/chunk_codec.h"
#include "ooc/store/store.h"

namespace meshpipe {
namespace import_detail {

namespace fs = std::filesystem;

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
inline void release(V& v) {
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
inline bool is_dropped(const FaceBatchBuf& b, size_t i, std::vector<uint64_t>& tmp) {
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
inline Eigen::Vector3f centroid(PagedFile& pos, size_t rec, const FaceBatchBuf& b, size_t i) {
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
inline void gather_records(const ReadFd& file, const std::vector<uint64_t>& ids, size_t rec,
                           char* out, std::vector<char>& page) {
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
inline void put_seam_records(const SeamRecords& r, std::vector<char>& out) {
  out.clear();
  BlobWriter w{out};
  w.put<uint64_t>(r.vertices.size());
  w.put<uint64_t>(r.borders.size());
  for (auto& [l, g] : r.vertices) w.put(l), w.put(g);
  for (const SeamBorder& b : r.borders)
    w.put(b.a), w.put(b.b), w.put(b.halfedge), w.put(static_cast<uint8_t>(b.forward));
}

/// The records of `chunk` whose global id (a border: its lower endpoint) is in [lo, hi).
inline void get_seam_records(const std::vector<char>& blob, const std::string& file,
                             uint64_t offset, uint32_t chunk, uint64_t lo, uint64_t hi,
                             SeamRecords& out) {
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

inline void put_seam_table(const SeamTable& s, std::vector<char>& out) {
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

inline SeamTable get_seam_table(const std::vector<char>& blob, const std::string& file,
                                uint64_t offset, uint32_t chunk) {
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
inline SeamTable merge_seam_tables(std::vector<SeamTable>& parts) {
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

}  // namespace import_detail
}  // namespace meshpipe
