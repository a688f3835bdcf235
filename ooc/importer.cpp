// Out-of-core import. The spatial partition is a kd-tree over face centroids built from a
// uniform sample, as in P. Cignoni, C. Rocchini, C. Montani, R. Scopigno, "External Memory
// Management and Simplification of Huge Meshes", IEEE TVCG 9(4), 2003, and the Nexus
// pipeline (F. Ponchio, "Multiresolution structures for interactive visualization of very
// large 3D datasets", PhD thesis, 2008): faces are routed to leaf buckets on disk, each leaf
// becomes an independent chunk, and vertices shared by several leaves are seam vertices.
#include "ooc/importer.h"

#include <fcntl.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <thread>

#include "core/memory.h"
#include "core/mesh_builder.h"
#include "ooc/chunk_cache.h"
#include "ooc/chunk_codec.h"
#include "ooc/mesh_io.h"
#include "ooc/paged_file.h"
#include "ooc/seam_match.h"
#include "ooc/store.h"

namespace fs = std::filesystem;

namespace meshpipe {

namespace {

constexpr uint32_t kMultiBit = 0x80000000u;

/// Frees a vector's memory (clear() keeps the capacity).
template <class V>
void release(V& v) {
  V().swap(v);
}
constexpr size_t kPage = 64 * 1024;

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
      throw IoError(path_ + ": write failed (disk full?): " + std::strerror(errno));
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

 private:
  std::string path_;
  std::FILE* f_ = nullptr;
  uint64_t bytes_ = 0;
};

/// A buffered sequential reader of a temporary file.
class SeqReader {
 public:
  explicit SeqReader(const std::string& path) : path_(path) {
    f_ = std::fopen(path.c_str(), "rb");
    if (!f_) throw IoError(path + ": cannot open: " + std::strerror(errno));
    std::setvbuf(f_, nullptr, _IOFBF, 4 << 20);
  }
  ~SeqReader() {
    if (f_) std::fclose(f_);
  }
  void read(void* p, size_t n) {
    if (n && std::fread(p, 1, n, f_) != n) throw IoError(path_ + ": temporary file truncated");
  }

 private:
  std::string path_;
  std::FILE* f_ = nullptr;
};

/// Pass 1: vertex records and face records to temporary files.
class SpoolSink : public MeshSink {
 public:
  SpoolSink(const std::string& dir) : vfile(dir + "/vertices.bin"), ffile(dir + "/faces.bin") {}
  void begin(const StreamHeader& h) override {
    header = h;
    for (auto& a : h.metadata.vertex_attributes) vcomp += a.components;
    for (auto& a : h.metadata.face_attributes) fcomp += a.components;
    for (auto& a : h.metadata.corner_attributes) ccomp += a.components;
    record_doubles = 3 + vcomp;
  }
  void vertices(const VertexBatch& b) override {
    const auto& specs = header.metadata.vertex_attributes;
    rec.resize(record_doubles);
    for (size_t i = 0; i < b.count; ++i) {
      const double* p = b.positions + 3 * i;
      std::memcpy(rec.data(), p, 3 * sizeof(double));
      bbox.add(Vec3(p[0], p[1], p[2]));
      size_t k = 3;
      for (size_t a = 0; a < specs.size(); ++a) {
        const int c = specs[a].components;
        std::memcpy(rec.data() + k, b.attributes[a] + c * i, c * sizeof(double));
        k += c;
      }
      vfile.write(rec.data(), record_doubles * sizeof(double));
    }
    n_vertices += b.count;
    if (progress && !progress()) throw Cancelled();
  }
  void faces(const FaceBatch& b) override {
    const auto& md = header.metadata;
    for (size_t f = 0; f < b.count; ++f) {
      const uint64_t o = b.offsets[f], k = b.offsets[f + 1] - o;
      const uint32_t arity = static_cast<uint32_t>(k);
      ffile.write(&arity, 4);
      ffile.write(b.indices + o, k * 8);
      for (size_t a = 0; a < md.face_attributes.size(); ++a) {
        const int c = md.face_attributes[a].components;
        ffile.write(b.attributes[a] + c * f, c * sizeof(double));
      }
      for (size_t a = 0; a < md.corner_attributes.size(); ++a) {
        const int c = md.corner_attributes[a].components;
        ffile.write(b.corner_attributes[a] + c * o, c * k * sizeof(double));
      }
    }
    n_faces += b.count;
    if (progress && !progress()) throw Cancelled();
  }
  void end(const ReadStats& s) override {
    stats = s;
    vfile.close();
    ffile.close();
  }

  StreamHeader header;
  ReadStats stats;
  SeqWriter vfile, ffile;
  size_t vcomp = 0, fcomp = 0, ccomp = 0, record_doubles = 3;
  uint64_t n_vertices = 0, n_faces = 0;
  BBox bbox;
  std::vector<double> rec;
  std::function<bool()> progress;
};

/// Reads face records of faces.bin one at a time.
struct FaceRecord {
  uint32_t arity = 0;
  std::vector<uint64_t> idx;
  std::vector<double> fattr, cattr;
};
void read_face(SeqReader& r, FaceRecord& f, size_t fcomp, size_t ccomp) {
  r.read(&f.arity, 4);
  f.idx.resize(f.arity);
  r.read(f.idx.data(), f.arity * 8);
  f.fattr.resize(fcomp);
  r.read(f.fattr.data(), fcomp * sizeof(double));
  f.cattr.resize(ccomp * f.arity);
  r.read(f.cattr.data(), f.cattr.size() * sizeof(double));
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

/// Per-leaf buckets of records in one file, written in blocks.
class Buckets {
 public:
  Buckets(const std::string& path, uint32_t n, size_t block)
      : path_(path), w_(path), buf_(n), extents_(n), counts_(n, 0), block_(block) {}
  void append(uint32_t leaf, const void* p, size_t n, bool is_face) {
    auto& b = buf_[leaf];
    const char* c = static_cast<const char*>(p);
    b.insert(b.end(), c, c + n);
    if (is_face) ++counts_[leaf];
    if (b.size() >= block_) spill(leaf);
  }
  void finish() {
    for (uint32_t i = 0; i < buf_.size(); ++i) spill(i);
    release(buf_);  // the block buffers are no longer needed: give their memory back
    w_.close();
  }
  std::vector<char> read(uint32_t leaf, int fd) const {
    size_t total = 0;
    for (auto& e : extents_[leaf]) total += e.second;
    std::vector<char> out(total);
    size_t at = 0;
    for (auto& e : extents_[leaf]) {
      pread_all(fd, e.first, e.second, out.data() + at, path_);
      at += e.second;
    }
    return out;
  }
  uint64_t faces(uint32_t leaf) const { return counts_[leaf]; }
  uint64_t bytes() const { return w_.bytes(); }
  const std::string& path() const { return path_; }

 private:
  void spill(uint32_t leaf) {
    auto& b = buf_[leaf];
    if (b.empty()) return;
    extents_[leaf].emplace_back(w_.bytes(), b.size());
    w_.write(b.data(), b.size());
    b.clear();
  }
  std::string path_;
  SeqWriter w_;
  std::vector<std::vector<char>> buf_;
  std::vector<std::vector<std::pair<uint64_t, uint64_t>>> extents_;
  std::vector<uint64_t> counts_;
  size_t block_;
};

/// Reads records of sorted ids from a file of fixed-size records, one pread per run of
/// records that share a page.
void gather_records(int fd, const std::string& path, const std::vector<uint64_t>& ids, size_t rec,
                    char* out) {
  std::vector<char> page;
  size_t i = 0;
  while (i < ids.size()) {
    const uint64_t first = ids[i] * rec;
    size_t j = i + 1;
    while (j < ids.size() && ids[j] * rec + rec - first <= kPage) ++j;
    const uint64_t span = ids[j - 1] * rec + rec - first;
    page.resize(span);
    pread_all(fd, first, span, page.data(), path);
    for (size_t k = i; k < j; ++k)
      std::memcpy(out + k * rec, page.data() + (ids[k] * rec - first), rec);
    i = j;
  }
}

struct LeafSummary {
  SeamRecords seam;
  BuildReport build;
  uint64_t edges = 0, boundary_edges = 0;
};

}  // namespace

ImportReport import_mesh(const std::string& input, const std::string& store_path,
                         const ImportOptions& opt) {
  const auto t0 = std::chrono::steady_clock::now();
  if (fs::exists(store_path))
    throw InvalidArgument(store_path + ": exists already; choose a new store name");
  const uint64_t budget = opt.memory_budget ? opt.memory_budget : default_memory_budget();
  const uint32_t chunk_faces = std::max<uint32_t>(opt.chunk_faces, 64);
  std::string tmp = opt.tmp_dir.empty() ? store_path + ".import-tmp" : opt.tmp_dir;
  static std::atomic<uint64_t> import_counter{0};
  tmp += "/meshpipe-import-" + std::to_string(::getpid()) + "-" + std::to_string(import_counter++);

  ImportReport rep;
  auto report = [&](double f) {
    if (opt.progress && !opt.progress(std::min(1.0, f))) throw Cancelled();
  };
  bool created_store = false;
  auto lap_start = std::chrono::steady_clock::now();
  auto lap = [&](const char* name) {
    const auto now = std::chrono::steady_clock::now();
    rep.pass_seconds.emplace_back(name, std::chrono::duration<double>(now - lap_start).count());
    lap_start = now;
  };
  try {
    fs::create_directories(tmp);
    // ---------------------------------------------------------------- pass 1: spool
    SpoolSink spool(tmp);
    {
      uint64_t file_bytes = fs::file_size(input);
      std::atomic<uint64_t> seen{0};
      (void)seen;
      ReadOptions ro = opt.read;
      ro.progress = [&](double f) {
        report(0.3 * f);
        return true;
      };
      (void)file_bytes;
      rep.read = read_stream(input, spool, ro);
    }
    const StreamHeader& header = spool.header;
    const uint64_t nv = spool.n_vertices, nf = spool.n_faces;
    rep.input_vertices = nv;
    rep.input_faces = nf;
    const size_t rec = spool.record_doubles * sizeof(double);
    const size_t fcomp = spool.fcomp, ccomp = spool.ccomp;
    const std::string vpath = tmp + "/vertices.bin", fpath = tmp + "/faces.bin";
    uint64_t temp_bytes = spool.vfile.bytes() + spool.ffile.bytes();

    lap("spool");
    // ---------------------------------------------------------------- pass 2: sample, kd-tree
    auto centroid = [&](PagedFile& pos, const FaceRecord& f) {
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      double p[3];
      for (uint64_t v : f.idx) {
        pos.read(v * rec, sizeof p, p);
        c += Eigen::Vector3d(p[0], p[1], p[2]);
      }
      c /= double(std::max<uint32_t>(1, f.arity));
      return Eigen::Vector3f(c.cast<float>());
    };
    KdTree tree;
    {
      const uint64_t expected_leaves = std::max<uint64_t>(1, (nf + chunk_faces - 1) / chunk_faces);
      const uint64_t want = std::min<uint64_t>(nf, std::max<uint64_t>(4096, 256 * expected_leaves));
      const uint64_t step = std::max<uint64_t>(1, want ? nf / want : 1);
      std::vector<Eigen::Vector3f> sample;
      sample.reserve(nf / step + 1);
      PagedFile pos(vpath, kPage, std::max<uint64_t>(kPage, budget / 4), false);
      SeqReader fr(fpath);
      FaceRecord f;
      for (uint64_t i = 0; i < nf; ++i) {
        read_face(fr, f, fcomp, ccomp);
        if (i % step == 0) sample.push_back(centroid(pos, f));
        if ((i & 0xfffff) == 0) report(0.3 + 0.05 * double(i) / double(nf));
      }
      if (sample.empty()) sample.push_back(Eigen::Vector3f::Zero());
      tree.build(sample, double(nf) / double(sample.size()), double(chunk_faces));
    }
    const uint32_t L = tree.leaves;

    lap("sample");
    // ---------------------------------------------------------------- pass 3: route
    const std::string lpath = tmp + "/vertex_leaf.bin";
    const size_t block = std::clamp<size_t>(budget / 8 / L, 4096, 1 << 20);
    Buckets buckets(tmp + "/buckets.bin", L, block);
    {
      PagedFile pos(vpath, kPage, std::max<uint64_t>(kPage, budget / 4), false);
      PagedFile leafs(lpath, kPage, std::max<uint64_t>(kPage, budget / 8), true);
      SeqReader fr(fpath);
      FaceRecord f;
      std::vector<char> buf;
      std::vector<uint64_t> sorted_idx;
      for (uint64_t i = 0; i < nf; ++i) {
        read_face(fr, f, fcomp, ccomp);
        // A face with a repeated index cannot be built: drop it here, so that it marks no
        // vertex as used by its leaf.
        sorted_idx = f.idx;
        std::sort(sorted_idx.begin(), sorted_idx.end());
        if (f.arity < 3 ||
            std::adjacent_find(sorted_idx.begin(), sorted_idx.end()) != sorted_idx.end()) {
          ++rep.degenerate_faces;
          continue;
        }
        const uint32_t leaf = tree.leaf(centroid(pos, f));
        for (uint64_t v : f.idx) {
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
        buf.clear();
        auto put = [&](const void* p, size_t n) {
          buf.insert(buf.end(), static_cast<const char*>(p), static_cast<const char*>(p) + n);
        };
        put(&f.arity, 4);
        put(f.idx.data(), f.arity * 8);
        put(f.fattr.data(), fcomp * 8);
        put(f.cattr.data(), f.cattr.size() * 8);
        buckets.append(leaf, buf.data(), buf.size(), true);
        if ((i & 0xfffff) == 0) report(0.35 + 0.2 * double(i) / double(std::max<uint64_t>(1, nf)));
      }
      // Unreferenced vertices go to the leaf that contains them.
      SeqReader vr(vpath);
      std::vector<double> r(spool.record_doubles);
      for (uint64_t v = 0; v < nv; ++v) {
        vr.read(r.data(), rec);
        uint32_t e;
        leafs.read(v * 4, 4, &e);
        if (e != 0) continue;
        const uint32_t leaf = tree.leaf(Eigen::Vector3f(float(r[0]), float(r[1]), float(r[2])));
        const uint32_t zero = 0;
        buckets.append(leaf, &zero, 4, false);
        buckets.append(leaf, &v, 8, false);
      }
      leafs.flush();
    }
    // The paged file only holds pages that were written: give it one word per vertex.
    fs::resize_file(lpath, nv * 4);
    buckets.finish();
    temp_bytes += buckets.bytes() + nv * 4;
    fs::remove(fpath);  // routed: the face spool is no longer needed

    lap("route");
    // ---------------------------------------------------------------- pass 4: build chunks
    Store store = Store::create(store_path);
    created_store = true;
    const int vfd = ::open(vpath.c_str(), O_RDONLY);
    const int lfd = ::open(lpath.c_str(), O_RDONLY);
    const int bfd = ::open(buckets.path().c_str(), O_RDONLY);
    if (vfd < 0 || lfd < 0 || bfd < 0) throw IoError(tmp + ": cannot reopen temporary files");
    struct Fds {
      int a, b, c;
      ~Fds() { ::close(a), ::close(b), ::close(c); }
    } fds{vfd, lfd, bfd};

    // Builds leaf `c` from its bucket: the chunk and its summary.
    auto build_leaf = [&](uint32_t c, LeafSummary* summary) {
      std::vector<char> data = buckets.read(c, bfd);
      std::vector<uint64_t> offsets{0}, gidx, isolated;
      std::vector<double> fattr, cattr;
      size_t at = 0;
      while (at < data.size()) {
        uint32_t arity;
        std::memcpy(&arity, data.data() + at, 4);
        at += 4;
        if (arity == 0) {
          uint64_t v;
          std::memcpy(&v, data.data() + at, 8);
          at += 8;
          isolated.push_back(v);
          continue;
        }
        const size_t base = gidx.size();
        gidx.resize(base + arity);
        std::memcpy(gidx.data() + base, data.data() + at, arity * 8);
        at += arity * 8;
        offsets.push_back(gidx.size());
        const size_t fb = fattr.size(), cb = cattr.size();
        fattr.resize(fb + fcomp);
        if (fcomp) std::memcpy(fattr.data() + fb, data.data() + at, fcomp * 8);
        at += fcomp * 8;
        cattr.resize(cb + ccomp * arity);
        if (ccomp) std::memcpy(cattr.data() + cb, data.data() + at, ccomp * arity * 8);
        at += ccomp * arity * 8;
      }
      data = std::vector<char>();
      // Distinct vertex ids in ascending order, and each corner's local index. Ids of a chunk
      // are usually close together: then a dense table over their range replaces sorting.
      std::vector<uint64_t> ids;
      std::vector<uint64_t> lidx(gidx.size());
      uint64_t lo = ~uint64_t(0), hi = 0;
      for (uint64_t g : gidx) lo = std::min(lo, g), hi = std::max(hi, g);
      for (uint64_t g : isolated) lo = std::min(lo, g), hi = std::max(hi, g);
      const size_t n_refs = gidx.size() + isolated.size();
      if (n_refs > 0 && hi - lo < 16 * uint64_t(n_refs) + 1024) {
        std::vector<uint32_t> dense(hi - lo + 1, 0);
        for (uint64_t g : gidx) dense[g - lo] = 1;
        for (uint64_t g : isolated) dense[g - lo] = 1;
        for (uint64_t k = 0; k < dense.size(); ++k)
          if (dense[k]) {
            dense[k] = static_cast<uint32_t>(ids.size());
            ids.push_back(lo + k);
          }
        for (size_t i = 0; i < gidx.size(); ++i) lidx[i] = dense[gidx[i] - lo];
      } else {
        ids = gidx;
        ids.insert(ids.end(), isolated.begin(), isolated.end());
        std::sort(ids.begin(), ids.end());
        ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
        for (size_t i = 0; i < gidx.size(); ++i)
          lidx[i] = std::lower_bound(ids.begin(), ids.end(), gidx[i]) - ids.begin();
      }
      std::vector<char> vrec(ids.size() * rec);
      gather_records(vfd, vpath, ids, rec, vrec.data());
      std::vector<uint32_t> lflag(ids.size());
      gather_records(lfd, lpath, ids, 4, reinterpret_cast<char*>(lflag.data()));

      auto chunk = std::make_unique<Chunk>(c);
      MeshBuilder mb(chunk->mesh);
      StreamHeader h = header;
      h.vertex_count = ids.size();
      h.face_count = offsets.size() - 1;
      mb.begin(h);
      {
        VertexBatch vb;
        vb.count = ids.size();
        std::vector<double> pos(3 * ids.size());
        std::vector<std::vector<double>> attrs(header.metadata.vertex_attributes.size());
        const double* r = reinterpret_cast<const double*>(vrec.data());
        for (size_t i = 0; i < ids.size(); ++i)
          std::memcpy(&pos[3 * i], r + i * spool.record_doubles, 24);
        size_t k = 3;
        for (size_t a = 0; a < attrs.size(); ++a) {
          const int cc = header.metadata.vertex_attributes[a].components;
          attrs[a].resize(cc * ids.size());
          for (size_t i = 0; i < ids.size(); ++i)
            std::memcpy(&attrs[a][cc * i], r + i * spool.record_doubles + k, cc * 8);
          k += cc;
          vb.attributes.push_back(attrs[a].data());
        }
        vb.positions = pos.data();
        mb.vertices(vb);
      }
      {
        FaceBatch fb;
        fb.count = offsets.size() - 1;
        fb.offsets = offsets.data();
        fb.indices = lidx.data();
        size_t k = 0;
        std::vector<std::vector<double>> fa(header.metadata.face_attributes.size());
        for (size_t a = 0; a < fa.size(); ++a) {
          const int cc = header.metadata.face_attributes[a].components;
          fa[a].resize(cc * fb.count);
          for (size_t f = 0; f < fb.count; ++f)
            std::memcpy(&fa[a][cc * f], &fattr[f * fcomp + k], cc * 8);
          k += cc;
          fb.attributes.push_back(fa[a].data());
        }
        k = 0;
        std::vector<std::vector<double>> ca(header.metadata.corner_attributes.size());
        const uint64_t corners = offsets.back();
        for (size_t a = 0; a < ca.size(); ++a) {
          const int cc = header.metadata.corner_attributes[a].components;
          ca[a].resize(cc * corners);
          for (size_t f = 0; f < fb.count; ++f) {
            const uint64_t o = offsets[f], n = offsets[f + 1] - o;
            // cattr holds, per face, ccomp values per corner grouped by attribute.
            const double* src = &cattr[o * ccomp];
            for (uint64_t i = 0; i < n; ++i)
              std::memcpy(&ca[a][cc * (o + i)], src + k * n + cc * i, cc * 8);
          }
          k += cc;
          fb.corner_attributes.push_back(ca[a].data());
        }
        mb.faces(fb);
      }
      {
        std::vector<uint8_t> keep(ids.size());
        for (size_t i = 0; i < ids.size(); ++i) keep[i] = (lflag[i] & kMultiBit) ? 1 : 0;
        mb.set_keep_fans(std::move(keep));
      }
      mb.end(ReadStats{});
      HalfedgeMesh& m = chunk->mesh;
      chunk->global_ids.resize(m.vertices_size());
      for (uint32_t i = 0; i < m.vertices_size(); ++i)
        chunk->global_ids[i] = i < ids.size() ? ids[i] : local_global_id(c, i);
      if (summary) {
        summary->build = mb.report();
        summary->edges = m.n_edges();
        for (Edge e : m.edges()) summary->boundary_edges += m.is_boundary(e);
        summary->seam = collect_seam_records(
            *chunk, [&](uint32_t v) { return v < ids.size() && (lflag[v] & kMultiBit); });
      }
      return chunk;
    };

    // Chunks built in 4a are kept for 4b while they fit a third of the budget.
    const uint64_t est_chunk_bytes = uint64_t(chunk_faces) * 600;
    const int hw = std::max(1u, std::thread::hardware_concurrency());
    const int conc = static_cast<int>(
        std::clamp<uint64_t>(budget / 2 / std::max<uint64_t>(1, est_chunk_bytes), 1, hw));
    tbb::task_arena arena(conc);
    std::vector<LeafSummary> summaries(L);
    std::vector<std::unique_ptr<Chunk>> kept(L);
    std::atomic<uint64_t> kept_bytes{0}, done{0};
    const std::string spill_path = tmp + "/spill.bin";
    SeqWriter spill(spill_path);
    std::mutex spill_mutex;
    std::vector<std::pair<uint64_t, uint64_t>> spill_at(L, {0, 0});
    std::mutex progress_mutex;
    std::atomic<bool> cancel{false};
    auto tick = [&](double base, double span) {
      const uint64_t d = ++done;
      std::lock_guard<std::mutex> lock(progress_mutex);
      if (opt.progress && !opt.progress(base + span * double(d) / double(L))) cancel = true;
    };
    arena.execute([&] {
      tbb::parallel_for(uint32_t(0), L, [&](uint32_t c) {
        if (cancel) return;
        auto chunk = build_leaf(c, &summaries[c]);
        const uint64_t b = chunk->memory_bytes();
        if (kept_bytes.fetch_add(b) + b <= budget / 3) {
          kept[c] = std::move(chunk);
        } else {
          kept_bytes.fetch_sub(b);
          // Spill the built chunk (encoded, compressed) instead of building it again later.
          std::vector<uint8_t> bytes = encode_chunk(*chunk);
          std::lock_guard<std::mutex> lock(spill_mutex);
          spill_at[c] = {spill.bytes(), bytes.size()};
          spill.write(bytes.data(), bytes.size());
        }
        tick(0.55, 0.2);
      });
    });
    if (cancel) throw Cancelled();

    lap("build");
    // ---- match seams: vertex copies and border twins
    std::vector<SeamRecords> records(L);
    for (uint32_t c = 0; c < L; ++c) records[c] = std::move(summaries[c].seam);
    SeamMatchStats match_stats;
    std::vector<SeamTable> seams = match_seams(records, &match_stats);
    release(records);
    rep.unmatched_borders = match_stats.unmatched_borders;
    const uint64_t distinct_seam = match_stats.seam_vertices;
    const uint64_t matched = match_stats.matched_borders;

    lap("match");
    // ---- 4b: attach seam tables and write the chunks
    spill.close();
    temp_bytes += spill.bytes();
    const int sfd = ::open(spill_path.c_str(), O_RDONLY);
    if (sfd < 0) throw IoError(spill_path + ": cannot reopen");
    struct Fd {
      int fd;
      ~Fd() { ::close(fd); }
    } sfd_guard{sfd};
    Manifest& man = store.staged();
    man.chunks.resize(L);
    for (uint32_t c = 0; c < L; ++c) man.chunks[c].id = c;
    done = 0;
    std::atomic<uint64_t> sum_edges{0}, sum_boundary{0}, owned_v{0}, faces{0};
    std::mutex minmax;
    rep.min_chunk_faces = ~uint64_t(0);
    arena.execute([&] {
      tbb::parallel_for(uint32_t(0), L, [&](uint32_t c) {
        if (cancel) return;
        std::unique_ptr<Chunk> chunk;
        if (kept[c]) {
          chunk = std::move(kept[c]);
        } else {
          std::vector<uint8_t> bytes(spill_at[c].second);
          pread_all(sfd, spill_at[c].first, bytes.size(), bytes.data(), spill_path);
          chunk = std::make_unique<Chunk>(decode_chunk(std::move(bytes), spill_path, c));
        }
        chunk->seams = std::move(seams[c]);
        ChunkInfo info = store.write_chunk(*chunk);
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
    man.bbox = spool.bbox;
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
      Chunk first = store.read_chunk(0);
      auto add = [&](ElementKind k, const HalfedgeMesh& m, const std::vector<std::string>& names,
                     const PropertyContainer& pc) {
        (void)m;
        for (auto& n : names) man.properties.push_back({k, n, pc.find(n)->type()});
      };
      const HalfedgeMesh& m = first.mesh;
      add(ElementKind::Vertex, m, m.vertex_properties(), m.vertex_property_container());
      add(ElementKind::Halfedge, m, m.halfedge_properties(), m.halfedge_property_container());
      add(ElementKind::Edge, m, m.edge_properties(), m.edge_property_container());
      add(ElementKind::Face, m, m.face_properties(), m.face_property_container());
    }
    lap("write");
    store.commit();
    created_store = false;  // committed: from here on, an error must not remove it
    rep.temp_bytes = temp_bytes;
    std::error_code ec;
    fs::remove_all(tmp, ec);
    if (opt.tmp_dir.empty()) fs::remove_all(store_path + ".import-tmp", ec);
    if (opt.progress) opt.progress(1.0);
  } catch (...) {
    std::error_code ec;
    fs::remove_all(tmp, ec);
    if (opt.tmp_dir.empty()) fs::remove_all(store_path + ".import-tmp", ec);
    if (created_store) fs::remove_all(store_path, ec);
    throw;
  }
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  rep.peak_rss_bytes = peak_rss_bytes();
  return rep;
}

}  // namespace meshpipe
