// Surface distance by dense sampling, as Metro does: P. Cignoni, C. Rocchini, R. Scopigno,
// "Metro: Measuring Error on Simplified Surfaces", Computer Graphics Forum 17(2), 1998.
// Closest points come from Embree point queries (rtcPointQuery with a point-triangle distance
// callback) over one BVH per chunk of the other surface, visited nearest chunk first.
#include "ops/compare.h"

#include <embree3/rtcore.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <sstream>

#include "core/error.h"
#include "core/geometry.h"
#include "core/memory.h"
#include "ooc/chunked_mesh.h"
#include "ooc/exec.h"

namespace meshpipe {

namespace {

/// One chunk of the target surface as an Embree scene, with double positions for exact
/// distances (Embree's float BVH only prunes).
/// Memory of a chunk's BVH: Embree's tree over its triangles with its vertex and index
/// buffers (about 75 bytes a triangle once built, 110 while it is built), and the points and
/// triangles kept for the exact
/// distances.
uint64_t bvh_bytes(uint64_t points, uint64_t triangles) {
  return points * 36 + triangles * 110;
}

/// Working memory of sampling one source chunk besides the BVHs it queries: the spatial
/// orders of its faces and vertices and the climbs' seeds, per face.
constexpr uint64_t kSampleBytesPerFace = 16;

/// Each mesh's share of a comparison's budget.
constexpr double kMeshShare = 0.4;

struct ChunkBvh {
  RTCScene scene = nullptr;
  std::vector<Vec3> points;  // relative to the origin
  std::vector<std::array<uint32_t, 3>> tris;
  size_t bytes = 0;
  ~ChunkBvh() {
    if (scene) rtcReleaseScene(scene);
  }
};

struct QueryState {
  const ChunkBvh* bvh;
  Vec3 p;
  double best2;
};

bool query_fn(RTCPointQueryFunctionArguments* args) {
  auto* q = static_cast<QueryState*>(args->userPtr);
  const auto& t = q->bvh->tris[args->primID];
  const Vec3 &a = q->bvh->points[t[0]], &b = q->bvh->points[t[1]], &c = q->bvh->points[t[2]];
  // the triangle's box first: most triangles a query meets are farther than the best so far
  double box2 = 0;
  for (int k = 0; k < 3; ++k) {
    const double lo = std::min({a[k], b[k], c[k]}), hi = std::max({a[k], b[k], c[k]});
    const double e = q->p[k] < lo ? lo - q->p[k] : q->p[k] > hi ? q->p[k] - hi : 0.0;
    box2 += e * e;
  }
  if (box2 >= q->best2) return false;
  const double d2 = point_triangle_distance2(q->p, a, b, c);
  if (d2 < q->best2) {
    q->best2 = d2;
    args->query->radius = static_cast<float>(std::sqrt(d2)) * 1.0001f + 1e-30f;
    return true;
  }
  return false;
}

double bbox_dist(const BBox& b, const Vec3& p) {
  const Vec3 d = (b.min - p).cwiseMax(p - b.max).cwiseMax(Vec3::Zero());
  return d.norm();
}

/// The BVHs of the target's chunks, built on demand and kept under a byte budget (LRU).
class Target {
 public:
  Target(const ChunkedMesh& m, RTCDevice dev, const Vec3& origin)
      : m_(m), dev_(dev), origin_(origin) {
    const uint32_t L = static_cast<uint32_t>(m.n_chunks());
    bounds_.resize(L);
    m.for_each_chunk([&](const Chunk& ch) {
      BBox b;
      for (Vertex v : ch.mesh.vertices())
        if (!ch.mesh.is_isolated(v)) b.add(ch.mesh.position(v));
      bounds_[ch.id] = b;
    });
  }
  const std::vector<BBox>& bounds() const { return bounds_; }
  /// What one thread's queries hold alive at most (Probe::kHeld BVHs of the largest chunk).
  uint64_t held_bytes() const {
    const uint64_t f = m_.largest_chunk_faces();
    return Probe::kHeld * bvh_bytes(f / 2 + 3, f);
  }
  void set_origin(const Vec3& o) { origin_ = o; }
  /// Bytes of BVHs kept (least recently used first out; the one in use stays).
  void set_budget(uint64_t bytes) {
    std::lock_guard<std::mutex> l(mu_);
    budget_ = bytes;
  }
  /// Drop every kept BVH.
  void clear() {
    std::lock_guard<std::mutex> l(mu_);
    cache_.clear();
    lru_.clear();
    bytes_ = 0;
  }
  const Vec3& origin() const { return origin_; }

  std::shared_ptr<const ChunkBvh> get(uint32_t c) {
    {
      std::lock_guard<std::mutex> l(mu_);
      auto it = cache_.find(c);
      if (it != cache_.end()) {
        lru_.remove(c);
        lru_.push_front(c);
        return it->second;
      }
    }
    auto bvh = std::make_shared<ChunkBvh>();
    {
      auto pin = m_.pin(c);
      const HalfedgeMesh& hm = pin->mesh;
      bvh->points.resize(hm.vertices_size());
      for (Vertex v : hm.vertices()) bvh->points[v.idx()] = hm.position(v) - origin_;
      std::vector<uint32_t> corner;
      for (Face f : hm.faces()) {
        corner.clear();
        for (Vertex v : hm.vertices(f)) corner.push_back(v.idx());
        for (size_t k = 1; k + 1 < corner.size(); ++k)
          bvh->tris.push_back({corner[0], corner[k], corner[k + 1]});
      }
    }
    bvh->scene = rtcNewScene(dev_);
    RTCGeometry g = rtcNewGeometry(dev_, RTC_GEOMETRY_TYPE_TRIANGLE);
    float* vb = static_cast<float*>(rtcSetNewGeometryBuffer(
        g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), bvh->points.size()));
    for (size_t i = 0; i < bvh->points.size(); ++i)
      for (int k = 0; k < 3; ++k) vb[3 * i + k] = static_cast<float>(bvh->points[i][k]);
    unsigned* ib = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
        g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), bvh->tris.size()));
    for (size_t i = 0; i < bvh->tris.size(); ++i)
      for (int k = 0; k < 3; ++k) ib[3 * i + k] = bvh->tris[i][k];
    rtcCommitGeometry(g);
    rtcAttachGeometry(bvh->scene, g);
    rtcReleaseGeometry(g);
    rtcCommitScene(bvh->scene);
    bvh->bytes = bvh_bytes(bvh->points.size(), bvh->tris.size());
    std::lock_guard<std::mutex> l(mu_);
    auto [it, fresh] = cache_.emplace(c, bvh);
    if (!fresh) return it->second;
    lru_.push_front(c);
    bytes_ += bvh->bytes;
    while (bytes_ > budget_ && lru_.size() > 1) {
      const uint32_t old = lru_.back();
      lru_.pop_back();
      bytes_ -= cache_[old]->bytes;
      cache_.erase(old);  // in use elsewhere: freed when that user lets go
    }
    return bvh;
  }

  /// What a run of queries from one source chunk remembers: the last query (its distance
  /// bounds the next one's: d(p) <= d(q) + |p - q|, which prunes the BVH walk to a small
  /// neighbourhood of p) and the BVHs it used last (no cache lock for them; they stay alive
  /// while held, even if the cache lets them go).
  struct Probe {
    bool valid = false;
    Vec3 p;
    double d = 0;
    static constexpr int kHeld = 2;
    std::array<std::pair<uint32_t, std::shared_ptr<const ChunkBvh>>, kHeld> held;
    int next = 0;
    const ChunkBvh* find(uint32_t c) const {
      for (const auto& [id, b] : held)
        if (b && id == c) return b.get();
      return nullptr;
    }
  };

  /// The chunks that can hold the nearest triangle of any point of `box`: every point of it is
  /// within D = d(centre) + half the diagonal of the surface, so its nearest triangle lies in
  /// a chunk whose bounds are within D of the box. (Each query then visits a few chunks, not
  /// all the chunks of a big store.)
  std::vector<uint32_t> near_chunks(const BBox& box) {
    std::vector<uint32_t> out;
    if (box.empty()) return out;
    const Vec3 c = 0.5 * (box.min + box.max);
    Probe pr;
    const double D = distance(c, pr) + 0.5 * box.diagonal();
    for (uint32_t k = 0; k < bounds_.size(); ++k) {
      if (bounds_[k].empty()) continue;
      const Vec3 gap =
          (bounds_[k].min - box.max).cwiseMax(box.min - bounds_[k].max).cwiseMax(Vec3::Zero());
      if (gap.norm() <= D * (1 + 1e-9)) out.push_back(k);
    }
    return out;
  }

  /// Distance from p (absolute coordinates) to the surface.
  /// `among`: the only chunks that can hold p's nearest triangle (see near_chunks), or null
  /// for all.
  double distance(const Vec3& p_abs, Probe& pr, const std::vector<uint32_t>* among = nullptr) {
    const Vec3 p = p_abs - origin_;
    // an upper bound from the last query (exact: the triangle inequality), else none
    const double bound =
        pr.valid ? pr.d + (p_abs - pr.p).norm() : std::numeric_limits<double>::infinity();
    // the chunks whose bounds are nearer than that, nearest first
    order_.clear();
    auto consider = [&](uint32_t c) {
      if (!bounds_[c].empty()) {
        const double d = bbox_dist(bounds_[c], p_abs);
        if (d <= bound) order_.emplace_back(d, c);
      }
    };
    if (among)
      for (uint32_t c : *among) consider(c);
    else
      for (uint32_t c = 0; c < bounds_.size(); ++c) consider(c);
    std::sort(order_.begin(), order_.end());
    // (if no triangle is nearer than the bound, the distance is the bound)
    QueryState q{nullptr, p, std::isfinite(bound) ? bound * bound : bound};
    for (auto& [d, c] : order_) {
      if (d * d > q.best2) break;
      const ChunkBvh* b = pr.find(c);
      if (!b) {
        auto got = get(c);
        b = got.get();
        pr.held[pr.next] = {c, std::move(got)};
        pr.next = (pr.next + 1) % Probe::kHeld;
      }
      if (b->tris.empty()) continue;
      q.bvh = b;
      RTCPointQuery pq;
      pq.x = float(p.x()), pq.y = float(p.y()), pq.z = float(p.z());
      pq.time = 0;
      pq.radius = std::isfinite(q.best2) ? float(std::sqrt(q.best2)) * 1.0001f + 1e-30f
                                         : std::numeric_limits<float>::infinity();
      RTCPointQueryContext ctx;
      rtcInitPointQueryContext(&ctx);
      rtcPointQuery(b->scene, &pq, &ctx, query_fn, &q);
    }
    const double r = std::sqrt(q.best2);
    pr.valid = std::isfinite(r);
    pr.p = p_abs;
    pr.d = r;
    return r;
  }

 private:
  const ChunkedMesh& m_;
  RTCDevice dev_;
  Vec3 origin_;
  uint64_t budget_ = 0;  // (set_budget, per direction)
  std::vector<BBox> bounds_;
  std::mutex mu_;
  std::map<uint32_t, std::shared_ptr<const ChunkBvh>> cache_;
  std::list<uint32_t> lru_;
  uint64_t bytes_ = 0;
  static thread_local std::vector<std::pair<double, uint32_t>> order_;
};
thread_local std::vector<std::pair<double, uint32_t>> Target::order_;

struct Accum {
  std::atomic<uint64_t> n{0}, edge_n{0};
  double max = -1, sum = 0, sum2 = 0;
  Vec3 max_at = Vec3::Zero();
  std::mutex mu;
  /// `mx_at`: where `mx` was found (a chunk keeps the first of its equal maxima, in its own
  /// order). Of chunks' equal maxima, the point first in x, y, z: the same whatever order the
  /// chunks come in.
  void add(uint64_t k, uint64_t ek, double mx, const Vec3& mx_at, double s, double s2) {
    n += k;
    edge_n += ek;
    std::lock_guard<std::mutex> l(mu);
    if (mx > max || (mx == max && std::lexicographical_compare(mx_at.data(), mx_at.data() + 3,
                                                               max_at.data(), max_at.data() + 3)))
      max = mx, max_at = mx_at;
    sum += s;
    sum2 += s2;
  }
  DistanceStats stats() const {
    DistanceStats d;
    d.samples = n;
    d.edge_samples = edge_n;
    d.max = std::max(0.0, max);
    d.max_at = max_at;
    d.mean = n ? sum / n : 0;
    d.rms = n ? std::sqrt(sum2 / n) : 0;
    return d;
  }
};

/// A surface's area and the length of its edges (each face's perimeter, halved: an edge
/// between two faces counted once).
struct SurfaceSize {
  double area = 0, edges = 0;
};

SurfaceSize surface_size(const ChunkedMesh& m, std::atomic<uint64_t>& faces) {
  std::mutex mu;
  SurfaceSize all;
  m.for_each_chunk([&](const Chunk& ch) {
    SurfaceSize s;
    std::vector<Vec3> c;
    for (Face f : ch.mesh.faces()) {
      c.clear();
      for (Vertex v : ch.mesh.vertices(f)) c.push_back(ch.mesh.position(v));
      for (size_t k = 1; k + 1 < c.size(); ++k)
        s.area += 0.5 * (c[k] - c[0]).cross(c[k + 1] - c[0]).norm();
      for (size_t k = 0; k < c.size(); ++k) s.edges += 0.5 * (c[(k + 1) % c.size()] - c[k]).norm();
    }
    faces += ch.mesh.n_faces();
    std::lock_guard<std::mutex> l(mu);
    all.area += s.area;
    all.edges += s.edges;
  });
  return all;
}

/// Where a chunk's largest distances were found, for refining: the point a + u (b - a) +
/// v (c - a) of a triangle of the surface.
struct Seed {
  double d;
  Vec3 a, b, c;
  double u, v;
};

/// The largest distances of a chunk's samples, one per triangle, at most `capacity` (spread
/// over many triangles: the 16 largest of a whole mesh can all lie around one broad peak and
/// miss a sharper one a few faces away).
class Seeds {
 public:
  explicit Seeds(size_t capacity) : cap_(capacity) {}
  /// `tri`: the triangle's key (the same triangle keeps its largest).
  void offer(double d, uint64_t tri, const Vec3& a, const Vec3& b, const Vec3& c, double u,
             double v) {
    if (s_.size() == cap_ && d <= s_[low_].d) return;
    size_t at = s_.size();
    for (size_t i = 0; i < s_.size(); ++i)
      if (key_[i] == tri) at = i;
    if (at < s_.size() && d <= s_[at].d) return;
    if (at == s_.size() && s_.size() == cap_) at = low_;
    const Seed x{d, a, b, c, u, v};
    if (at == s_.size()) {
      s_.push_back(x);
      key_.push_back(tri);
    } else {
      s_[at] = x;
      key_[at] = tri;
    }
    low_ = 0;
    for (size_t i = 1; i < s_.size(); ++i)
      if (s_[i].d < s_[low_].d) low_ = i;
  }
  const std::vector<Seed>& all() const { return s_; }
  /// The triangles' keys, as all() has them.
  const std::vector<uint64_t>& keys() const { return key_; }

 private:
  size_t cap_;
  std::vector<Seed> s_;
  std::vector<uint64_t> key_;
  size_t low_ = 0;
};

/// The sizes compare measures: squares of distances and areas stay far from overflow and
/// underflow in doubles, and Embree's floats (positions relative to the centre) and their
/// squares stay normal floats.
constexpr double kMinSize = 1e-12, kMaxSize = 1e12;

/// Seeds a surface climbs from, in all: spread over its chunks, 16 to 256 a chunk.
constexpr size_t kSeedsPerSurface = 4096;

/// The largest distance near a seed: a pattern search over its triangle (steps along u, v
/// and u - v, halved when none climbs), from `h` (a step in u and v) down to 1e-4 of it.
/// Returns the distance and its point.
template <class F>
std::pair<double, Vec3> climb(const Seed& s, double h, F&& distance) {
  double u = s.u, v = s.v, best = s.d;
  auto at = [&](double x, double y) {
    x = std::clamp(x, 0.0, 1.0);
    y = std::clamp(y, 0.0, 1.0 - x);
    return std::make_pair(Vec3(s.a + x * (s.b - s.a) + y * (s.c - s.a)),
                          std::array<double, 2>{x, y});
  };
  constexpr int kSteps = 6, kMaxQueries = 160;
  const double dirs[kSteps][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}, {1, -1}, {-1, 1}};
  int queries = 0;
  for (const double h_end = 1e-4 * h; h > h_end && queries < kMaxQueries;) {
    bool moved = false;
    for (const auto& dv : dirs) {
      const auto [p, uv] = at(u + h * dv[0], v + h * dv[1]);
      const double d = distance(p);
      ++queries;
      if (d > best) {
        best = d, u = uv[0], v = uv[1], moved = true;
        break;
      }
    }
    if (!moved) h *= 0.5;
  }
  return {best, Vec3(s.a + u * (s.b - s.a) + v * (s.c - s.a))};
}

/// A surface of fewer chunks than this (a mesh file is one) has each chunk sampled in blocks
/// of about kSampleBlock samples, its faces in spatial order, in parallel; a surface of more
/// chunks (a store) is sampled chunk by chunk, each in its own order, the chunks in parallel.
constexpr size_t kBlockedBelowChunks = 8;
constexpr double kSampleBlock = 65536;

/// `n` items in Morton (Z) order of `point(i)` in `box`, 21 bits an axis.
template <class F>
std::vector<uint32_t> spatial_order(size_t n, const BBox& box, F&& point) {
  const Vec3 ext = box.max - box.min;
  std::vector<std::pair<uint64_t, uint32_t>> key(n);
  tbb::parallel_for(size_t(0), n, [&](size_t i) {
    const Vec3 p = point(i);
    uint32_t c[3];
    for (int k = 0; k < 3; ++k) {
      const double t = ext[k] > 0 ? (p[k] - box.min[k]) / ext[k] : 0.0;
      c[k] = uint32_t(std::clamp(t, 0.0, 1.0) * double(0x1fffff));
    }
    key[i] = {morton_code(c[0], c[1], c[2]), uint32_t(i)};
  });
  std::sort(key.begin(), key.end());
  std::vector<uint32_t> out(n);
  for (size_t i = 0; i < n; ++i) out[i] = key[i].second;
  return out;
}

/// What one run of samples found.
struct Partial {
  uint64_t n = 0, en = 0;
  double mx = -1, s = 0, s2 = 0;
  Vec3 mx_at = Vec3::Zero();
  void top(double d, const Vec3& p) {
    if (d > mx) mx = d, mx_at = p;
  }
  /// A later run's (in the order the runs stand for: the first of equal maxima stays).
  void add(const Partial& o) {
    n += o.n, en += o.en, s += o.s, s2 += o.s2;
    top(o.mx, o.mx_at);
  }
};

/// Sample `src` (vertices + `density` samples per unit area, + `edge_density` per unit
/// length of edge, for the maximum) and measure against `dst`; with `refine`, the largest
/// distances found in each chunk are climbed from (for the maximum).
/// `src_bounds`: the bounds of src's chunks (its own Target's).
void one_way(const ChunkedMesh& src, const std::vector<BBox>& src_bounds, Target& dst,
             double density, double edge_density, bool refine, uint64_t seed, Accum& acc,
             const ProgressFn& progress) {
  const size_t seeds_per_chunk =
      std::clamp<size_t>(kSeedsPerSurface / std::max<size_t>(1, src.n_chunks()), 16, 256);
  src.for_each_chunk(
      [&](const Chunk& ch) {
        const HalfedgeMesh& m = ch.mesh;
        // A run of samples: the vertices `verts` and the faces `faces` (null: all, in the
        // mesh's order), its random numbers from `run`, the chunks of dst near `box`.
        auto sample = [&](const std::vector<uint32_t>* verts, const std::vector<uint32_t>* faces,
                          size_t v0, size_t v1, size_t f0, size_t f1, uint64_t run, const BBox& box,
                          Seeds& seeds) {
          Partial r;
          std::mt19937_64 rng(seed * 0x9E3779B97F4A7C15ull + ch.id + (run << 40));
          std::uniform_real_distribution<double> U(0.0, 1.0);
          // (the edges' own random numbers: the area samples stay those of a run without)
          std::mt19937_64 rng_e(seed * 0xD1B54A32D192ED03ull + ch.id + (run << 40));
          Target::Probe probe;
          const std::vector<uint32_t> among = dst.near_chunks(box);
          auto measure = [&](const Vec3& p) {
            const double d = dst.distance(p, probe, &among);
            ++r.n;
            r.top(d, p);
            r.s += d;
            r.s2 += d * d;
            return d;
          };
          for (size_t i = v0; i < v1; ++i) {
            const Vertex v(verts ? (*verts)[i] : uint32_t(i));
            if (!m.is_isolated(v) && ch.owns(v)) measure(m.position(v));
          }
          double carry = U(rng), carry_e = U(rng_e);
          std::vector<Vec3> c;
          for (size_t i = f0; i < f1; ++i) {
            const Face f(faces ? (*faces)[i] : uint32_t(i));
            if (!m.is_valid(f)) continue;
            c.clear();
            for (Vertex v : m.vertices(f)) c.push_back(m.position(v));
            for (size_t k = 1; k + 1 < c.size(); ++k) {
              const double area = 0.5 * (c[k] - c[0]).cross(c[k + 1] - c[0]).norm();
              carry += area * density;
              while (carry >= 1.0) {
                carry -= 1.0;
                double r1 = U(rng), r2 = U(rng);
                if (r1 + r2 > 1) r1 = 1 - r1, r2 = 1 - r2;
                const double d = measure(c[0] + r1 * (c[k] - c[0]) + r2 * (c[k + 1] - c[0]));
                if (refine)
                  seeds.offer(d, uint64_t(f.idx()) << 8 | k, c[0], c[k], c[k + 1], r1, r2);
              }
            }
            if (edge_density > 0) {  // each face samples its side of its edges (half of them)
              Vec3 mid(0, 0, 0);
              for (const Vec3& x : c) mid += x;
              mid /= double(c.size());
              for (size_t k = 0; k < c.size(); ++k) {
                const Vec3 &e0 = c[k], &e1 = c[(k + 1) % c.size()];
                carry_e += 0.5 * (e1 - e0).norm() * edge_density;
                while (carry_e >= 1.0) {
                  carry_e -= 1.0;
                  const double t = U(rng_e);
                  const Vec3 p = e0 + t * (e1 - e0);
                  const double d = dst.distance(p, probe, &among);
                  r.top(d, p);
                  ++r.en;
                  // (climbed from over the part of the face between the edge and its centre)
                  if (refine)
                    seeds.offer(d, uint64_t(f.idx()) << 8 | (128 + (k & 127)), e0, e1, mid, t, 0.0);
                }
              }
            }
          }
          return r;
        };
        Partial all;
        Seeds seeds(seeds_per_chunk);
        // (the samples this chunk takes, about: its vertices and its area's)
        double area = 0;
        if (src.n_chunks() < kBlockedBelowChunks)
          for (Face f : m.faces()) {
            Vec3 p0(0, 0, 0), p1(0, 0, 0);
            int k = 0;
            for (Vertex v : m.vertices(f)) {
              if (k == 0) p0 = m.position(v);
              if (k >= 2) area += 0.5 * (p1 - p0).cross(m.position(v) - p0).norm();
              p1 = m.position(v);
              ++k;
            }
          }
        const size_t nb = std::min<size_t>(
            m.faces_size(), size_t((area * density + double(m.vertices_size())) / kSampleBlock));
        if (src.n_chunks() >= kBlockedBelowChunks || nb <= 1) {
          all = sample(nullptr, nullptr, 0, m.vertices_size(), 0, m.faces_size(), 0,
                       src_bounds[ch.id], seeds);
        } else {
          // in blocks, in parallel: each a compact piece of the surface (its queries visit
          // the few chunks of dst near it, which stay cached), with random numbers of its own
          // (the result does not depend on the threads)
          const BBox& box = src_bounds[ch.id];
          const std::vector<uint32_t> fo = spatial_order(m.faces_size(), box, [&](size_t i) {
            Vec3 c(0, 0, 0);
            int k = 0;
            if (m.is_valid(Face(uint32_t(i))))
              for (Vertex v : m.vertices(Face(uint32_t(i)))) c += m.position(v), ++k;
            return k ? Vec3(c / k) : Vec3(box.min);
          });
          const std::vector<uint32_t> vo = spatial_order(
              m.vertices_size(), box, [&](size_t i) { return m.position(Vertex(uint32_t(i))); });
          std::vector<Partial> parts(nb);
          std::vector<Seeds> block_seeds(nb, Seeds(seeds_per_chunk));
          tbb::parallel_for(size_t(0), nb, [&](size_t b) {
            const size_t f0 = fo.size() * b / nb, f1 = fo.size() * (b + 1) / nb;
            const size_t v0 = vo.size() * b / nb, v1 = vo.size() * (b + 1) / nb;
            BBox bb;
            for (size_t i = f0; i < f1; ++i)
              if (m.is_valid(Face(fo[i])))
                for (Vertex v : m.vertices(Face(fo[i]))) bb.add(m.position(v));
            for (size_t i = v0; i < v1; ++i) bb.add(m.position(Vertex(vo[i])));
            parts[b] = sample(&vo, &fo, v0, v1, f0, f1, b + 1, bb, block_seeds[b]);
          });
          for (size_t b = 0; b < nb; ++b) {
            all.add(parts[b]);
            for (size_t i = 0; i < block_seeds[b].all().size(); ++i) {
              const Seed& sd = block_seeds[b].all()[i];
              seeds.offer(sd.d, block_seeds[b].keys()[i], sd.a, sd.b, sd.c, sd.u, sd.v);
            }
          }
        }
        // the step a climb starts with: about the samples' spacing, in the seed's triangle
        const double spacing = density > 0 ? 1.0 / std::sqrt(density) : 0.0;
        const std::vector<uint32_t> among = dst.near_chunks(src_bounds[ch.id]);
        const std::vector<Seed>& sds = seeds.all();
        std::vector<std::pair<double, Vec3>> climbed(sds.size(), {-1.0, Vec3::Zero()});
        std::vector<uint64_t> climb_queries(sds.size(), 0);
        tbb::parallel_for(size_t(0), sds.size(), [&](size_t i) {
          const Seed& sd = sds[i];
          const double len = std::min((sd.b - sd.a).norm(), (sd.c - sd.a).norm());
          const double h = len > 0 ? std::min(0.5, spacing / len) : 0.0;
          if (h > 0) {
            Target::Probe probe;
            climbed[i] = climb(sd, h, [&](const Vec3& p) {
              ++climb_queries[i];
              return dst.distance(p, probe, &among);
            });
          }
        });
        for (size_t i = 0; i < sds.size(); ++i) {
          all.en += climb_queries[i];
          if (climbed[i].first >= 0) all.top(climbed[i].first, climbed[i].second);
        }
        acc.add(all.n, all.en, all.mx, all.mx_at, all.s, all.s2);
      },
      progress, dst.held_bytes() + src.largest_chunk_faces() * kSampleBytesPerFace);
}

}  // namespace

CompareResult compare_meshes(const ChunkedMesh& a, const ChunkedMesh& b,
                             const CompareOptions& opt) {
  const auto t0 = std::chrono::steady_clock::now();
  // The budget: each mesh gets kMeshShare of it (twice that if they are one), shared by its
  // cache, the BVHs of its chunks while the other's samples query them, and the BVHs its own
  // sampling threads hold (their runs' leases); the rest is for Embree's own allocations
  // (per-thread blocks, build scratch), which no lease counts.
  const uint64_t budget = opt.memory_budget
                              ? opt.memory_budget
                              : std::min(a.memory_budget().total(), b.memory_budget().total());
  const bool same = &a == &b;
  MemoryBudget::Cap cap_a =
      a.memory_budget().cap(uint64_t(double(budget) * kMeshShare * (same ? 2 : 1)));
  MemoryBudget::Cap cap_b =
      same ? MemoryBudget::Cap() : b.memory_budget().cap(uint64_t(double(budget) * kMeshShare));
  std::atomic<uint64_t> fa{0}, fb{0};
  const SurfaceSize size_a = surface_size(a, fa), size_b = surface_size(b, fb);
  if (fa == 0 || fb == 0) throw InvalidArgument("compare: both meshes need faces");
  // (Embree's default: it builds with TBB's threads. Its "threads=1" caps TBB's parallelism
  // in the whole process while the device lives: the queries then ran on one core)
  RTCDevice dev = rtcNewDevice(nullptr);
  if (!dev) throw InvalidArgument("compare: Embree could not start");
  struct DevGuard {
    RTCDevice d;
    ~DevGuard() { rtcReleaseDevice(d); }
  } guard{dev};
  // origin: centre of both meshes' bounds (computed by the targets)
  CompareResult r;
  Target ta(a, dev, Vec3::Zero()), tb(b, dev, Vec3::Zero());
  BBox all;
  for (auto& x : ta.bounds()) all.add(x);
  for (auto& x : tb.bounds()) all.add(x);
  const Vec3 origin = all.empty() ? Vec3::Zero() : Vec3(0.5 * all.min + 0.5 * all.max);
  // squared distances and areas are taken in doubles: sizes whose squares overflow or
  // underflow would give infinite or zero distances, not an answer
  if (!all.empty()) {
    const double size = (all.max - all.min).cwiseAbs().maxCoeff();
    if (!(size <= kMaxSize) || (size > 0 && size < kMinSize)) {
      std::ostringstream m;
      m << "compare: the meshes are " << size << " across; compare measures meshes from "
        << kMinSize << " to " << kMaxSize << " across (scale them into that range)";
      throw InvalidArgument(m.str());
    }
  }
  r.diagonal = all.diagonal();
  ta.set_origin(origin);
  tb.set_origin(origin);
  const uint64_t n_samples =
      opt.samples ? opt.samples : std::min<uint64_t>(20000000, 10 * std::max<uint64_t>(fa, fb));
  Accum ab, ba;
  ProgressFn p1, p2;
  if (opt.progress) {
    p1 = [&](double f) { return opt.progress(0.5 * f); };
    p2 = [&](double f) { return opt.progress(0.5 + 0.5 * f); };
  }
  // area samples per unit area; edge samples per unit length at their spacing, at most a
  // quarter of n_samples a side (on a fine surface its vertices and the climbs find what its
  // edges would)
  auto density = [&](const SurfaceSize& z) { return z.area > 0 ? n_samples / z.area : 0.0; };
  auto edge_density = [&](const SurfaceSize& z) {
    if (!opt.sample_edges || !(z.edges > 0)) return 0.0;
    return std::min(std::sqrt(density(z)), 0.25 * n_samples / z.edges);
  };
  // One direction at a time: the target's BVHs are leased from its mesh's budget (what its
  // work share holds besides the sampling threads' own when both are one mesh, at least one
  // chunk's) and dropped after.
  auto one_way_within = [&](const ChunkedMesh& src, const Target& from, const ChunkedMesh& to,
                            Target& dst, const SurfaceSize& z, uint64_t seed, Accum& acc,
                            const ProgressFn& p) {
    MemoryBudget& mb = to.memory_budget();
    const uint64_t held = same ? uint64_t(max_threads()) * dst.held_bytes() : 0;
    const uint64_t room = mb.work_available();
    MemoryBudget::Lease bvhs =
        mb.lease_up_to("compare: BVHs", room > held ? room - held : 0, dst.held_bytes() / 2);
    dst.set_budget(bvhs.bytes());
    one_way(src, from.bounds(), dst, density(z), edge_density(z), opt.refine_max, seed, acc, p);
    dst.clear();
  };
  one_way_within(a, ta, b, tb, size_a, opt.seed, ab, p1);
  one_way_within(b, tb, a, ta, size_b, opt.seed + 1, ba, p2);
  r.a_to_b = ab.stats();
  r.b_to_a = ba.stats();
  r.symmetric.samples = r.a_to_b.samples + r.b_to_a.samples;
  r.symmetric.edge_samples = r.a_to_b.edge_samples + r.b_to_a.edge_samples;
  r.symmetric.max = std::max(r.a_to_b.max, r.b_to_a.max);
  r.symmetric.max_at = r.b_to_a.max > r.a_to_b.max ? r.b_to_a.max_at : r.a_to_b.max_at;
  const double n = double(r.symmetric.samples);
  r.symmetric.mean = n ? (ab.sum + ba.sum) / n : 0;
  r.symmetric.rms = n ? std::sqrt((ab.sum2 + ba.sum2) / n) : 0;
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

std::string to_text(const CompareResult& r) {
  std::ostringstream o;
  o.precision(6);
  auto row = [&](const char* name, const DistanceStats& d) {
    const double D = r.diagonal > 0 ? r.diagonal : 1;
    o << name << ": " << d.samples << " samples";
    if (d.edge_samples) o << " (+" << d.edge_samples << " on edges)";
    o << "  max " << d.max << " (" << 100 * d.max / D << "%)  mean " << d.mean << " ("
      << 100 * d.mean / D << "%)  rms " << d.rms << " (" << 100 * d.rms / D << "%)\n";
  };
  o << "bounding box diagonal " << r.diagonal << " (percentages are of it)\n";
  row("A -> B", r.a_to_b);
  row("B -> A", r.b_to_a);
  row("symmetric (Hausdorff)", r.symmetric);
  if (r.symmetric.samples) {
    const Vec3& p = r.symmetric.max_at;
    o << "largest distance at (" << p.x() << ", " << p.y() << ", " << p.z() << ") on "
      << (r.b_to_a.max > r.a_to_b.max ? "B" : "A") << "\n";
  }
  o << "time " << r.seconds << " s\n";
  return o.str();
}

}  // namespace meshpipe
