// Quadric error metric edge collapse: M. Garland and P. S. Heckbert, "Surface Simplification
// Using Quadric Error Metrics", SIGGRAPH 1997 (area-weighted face quadrics, optimal placement
// by solving the 3x3 system, boundary constraint planes). The quality guards follow PMP's
// decimation (D. Sieger, M. Botsch, "The Polygon Mesh Processing Library", 2019, after
// Kobbelt, Campagna, Seidel 1998): normal cones for normal deviation, original vertices kept
// as samples on the faces for the Hausdorff guard, aspect ratio, edge length and valence.
//
// The default cost is the memoryless volume objective of P. Lindstrom and G. Turk, "Fast and
// Memory Efficient Polygonal Simplification", IEEE Visualization 1998 (the squared volume each
// current face sweeps when its corner moves, summed over the edge's faces), with a share of
// the input's quadrics to keep a long run from drifting; the quadrics alone are the option.
//
// Order of the collapses: batched passes first (every edge costed in parallel, the cheapest
// half applied in cost order in spatial parts on every core, skipping edges whose vertices
// already changed in the pass — the independent-set idea of parallel decimation, here with
// every check made on the live mesh), then a strictly greedy queue for the last collapses,
// which decide the largest error.
//
// The final fitting follows the distance energy of H. Hoppe, T. DeRose, T. Duchamp, J.
// McDonald, W. Stuetzle, "Mesh Optimization", SIGGRAPH 1993 (sample points projected onto
// the faces, vertex positions by linear least squares), with each vertex's quadric and its
// distance to the input's tangent plane at the nearest sample as regularizers.
#include "ops/simplify_qem.h"

#include "core/geometry.h"
#include "core/huge_alloc.h"

#include <Eigen/Dense>

#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <queue>
#include <stdexcept>
#include <tuple>

namespace meshpipe::qem {

uint64_t Curve::faces_at(double e, uint64_t faces_before) const {
  // error[] is non-decreasing: the run stops at the first sample whose running max exceeds e.
  auto it = std::upper_bound(error.begin(), error.end(), e);
  if (it == error.begin()) return faces_before;
  return faces[(it - error.begin()) - 1];
}

namespace {

/// `v` resized to `n` elements, element i = value(i), written in parallel (the first writes to
/// fresh pages, page faults and zeroing, are much of the cost of a big array here: the cores
/// share them).
template <class T, class F>
void parallel_fill(HugeVector<T>& v, size_t n, F&& value) {
  v.clear();
  v.resize(n);  // (default-initialized: unwritten)
  tbb::parallel_for(tbb::blocked_range<size_t>(0, n, size_t(1) << 16),
                    [&](const tbb::blocked_range<size_t>& r) {
                      for (size_t i = r.begin(); i != r.end(); ++i) v[i] = value(i);
                    });
}

/// Symmetric 4x4 quadric as 10 coefficients, plus the weight (area) it stands for.
/// (Trivial, so that a big array of them is not written twice: `Quadric q{}` is zero.)
struct Quadric {
  double a[10];  // xx xy xz xw yy yz yw zz zw ww
  double w;
  void add_plane(const Vec3& n, double d, double weight) {
    const double p[4] = {n.x(), n.y(), n.z(), d};
    int k = 0;
    for (int i = 0; i < 4; ++i)
      for (int j = i; j < 4; ++j) a[k++] += weight * p[i] * p[j];
    w += weight;
  }
  void operator+=(const Quadric& o) {
    for (int i = 0; i < 10; ++i) a[i] += o.a[i];
    w += o.w;
  }
  double eval(const Vec3& v) const {
    const double x = v.x(), y = v.y(), z = v.z();
    return a[0] * x * x + 2 * a[1] * x * y + 2 * a[2] * x * z + 2 * a[3] * x + a[4] * y * y +
           2 * a[5] * y * z + 2 * a[6] * y + a[7] * z * z + 2 * a[8] * z + a[9];
  }
  /// The minimizer, if the system is well conditioned: Cramer's rule on the 3x3 system (no
  /// branches but the test), rejecting nearly singular systems (flat or straight
  /// neighbourhoods: the caller uses the endpoints then). The matrix is a sum of plane
  /// quadrics, so positive semidefinite: its determinant is the product of its eigenvalues, and
  /// det <= eps * trace^3 bounds the smallest one relative to the largest.
  bool optimum(Vec3& out) const {
    const double xx = a[0], xy = a[1], xz = a[2], yy = a[4], yz = a[5], zz = a[7];
    const double c00 = yy * zz - yz * yz, c01 = xz * yz - xy * zz, c02 = xy * yz - xz * yy;
    const double det = xx * c00 + xy * c01 + xz * c02;
    const double tr = xx + yy + zz;
    if (!(det > kSingular * tr * tr * tr)) return false;
    const double c11 = xx * zz - xz * xz, c12 = xy * xz - xx * yz, c22 = xx * yy - xy * xy;
    const double bx = -a[3], by = -a[6], bz = -a[8], inv = 1.0 / det;
    out = Vec3((c00 * bx + c01 * by + c02 * bz) * inv, (c01 * bx + c11 * by + c12 * bz) * inv,
               (c02 * bx + c12 * by + c22 * bz) * inv);
    return std::isfinite(out.x()) && std::isfinite(out.y()) && std::isfinite(out.z());
  }
  static constexpr double kSingular = 1e-12;
};

/// A running sum of triangles' volume terms (see Engine::volume_quadric): the unnormalized
/// plane N = (p1 - p0) x (p2 - p0), d = -N.p0 of each, as a quadric. In scalars, kept in
/// registers (Eigen's packed dot product of a vector just built stalls on store forwarding).
struct VolumeSum {
  double xx = 0, xy = 0, xz = 0, xw = 0, yy = 0, yz = 0, yw = 0, zz = 0, zw = 0, ww = 0;
  VolumeSum() = default;
  explicit VolumeSum(const Quadric& q)
      : xx(q.a[0]),
        xy(q.a[1]),
        xz(q.a[2]),
        xw(q.a[3]),
        yy(q.a[4]),
        yz(q.a[5]),
        yw(q.a[6]),
        zz(q.a[7]),
        zw(q.a[8]),
        ww(q.a[9]) {}
  void add(const Vec3& p0, const Vec3& p1, const Vec3& p2) {
    const double ax = p1.x() - p0.x(), ay = p1.y() - p0.y(), az = p1.z() - p0.z();
    const double bx = p2.x() - p0.x(), by = p2.y() - p0.y(), bz = p2.z() - p0.z();
    const double nx = ay * bz - az * by, ny = az * bx - ax * bz, nz = ax * by - ay * bx;
    const double d = -(nx * p0.x() + ny * p0.y() + nz * p0.z());
    xx += nx * nx, xy += nx * ny, xz += nx * nz, xw += nx * d;
    yy += ny * ny, yz += ny * nz, yw += ny * d;
    zz += nz * nz, zw += nz * d, ww += d * d;
  }
  Quadric quadric() const { return Quadric{{xx, xy, xz, xw, yy, yz, yw, zz, zw, ww}, 0.0}; }
};

/// A cone of normals: every normal within `angle` of `axis`.
struct Cone {
  Vec3 axis{0, 0, 1};
  double angle = 0;
  void merge(const Cone& o) {
    const double d = std::acos(std::clamp(axis.dot(o.axis), -1.0, 1.0));
    if (d + o.angle <= angle) return;
    if (d + angle <= o.angle) {
      *this = o;
      return;
    }
    const double na = 0.5 * (angle + d + o.angle);
    if (na >= M_PI) {
      angle = M_PI;
      return;
    }
    // rotate axis towards o.axis by (na - angle)
    const double t = d > 1e-12 ? (na - angle) / d : 0.0;
    Vec3 n = (1 - t) * axis + t * o.axis;
    const double len = n.norm();
    if (len > 1e-12) axis = n / len;
    angle = na;
  }
};

constexpr double kBoundaryWeight = 10.0;

/// Share of the input quadric in the volume cost (see Engine::volume_quadric): enough to keep a
/// long run of memoryless collapses from drifting (at 0 the largest error grows), small enough
/// to keep the volume cost's lower mean error (large shares bring it to the quadric cost's).
constexpr double kVolumeMemory = 0.03;
/// The same for an edge with a vertex on a boundary, where the input quadric holds the
/// boundary planes that keep an open boundary's shape (the volume a face sweeps says little
/// about it, and memoryless boundary terms let a noisy border drift): large, so that a jagged
/// open border keeps the quadric cost's largest error.
constexpr double kVolumeMemoryBoundary = 300.0;

/// A monotone-ish priority queue over non-negative costs in logarithmic buckets (1/32 of an
/// octave wide, about 2%): push and pop in O(1) amortized. Within a bucket the order is
/// arbitrary, which matters less than the stale entries a lazy binary heap would sift.
template <class Item>
class BucketQueue {
 public:
  static constexpr int kPerOctave = 32, kOctaves = 440;  // 2^-220 .. 2^220
  BucketQueue() : buckets_(kPerOctave * kOctaves + 1) {}
  static size_t bucket(double cost) {
    if (!(cost > 0)) return 0;
    // the exponent and the top 5 bits of the mantissa: 32 buckets per octave, monotone
    uint64_t bits;
    std::memcpy(&bits, &cost, sizeof bits);
    const int64_t x = int64_t(bits >> 47) - ((int64_t(1023) - kOctaves / 2) << 5);
    if (x < 1) return 1;
    return std::min<size_t>(size_t(x), size_t(kPerOctave) * kOctaves);
  }
  void push(const Item& it) { push_bucket(bucket(it.cost), it); }
  void push_bucket(size_t b, const Item& it) {
    buckets_[b].push_back(it);
    if (b < lowest_) lowest_ = b;
    ++size_;
  }
  bool empty() const { return size_ == 0; }
  size_t size() const { return size_; }
  /// The bucket the last pop() came from (or below every entry's).
  size_t lowest() const { return lowest_; }
  /// An entry that comes out after the next pop() (k more on), if it is in the same bucket
  /// (for prefetching: what is pushed in between comes out first).
  const Item* ahead(size_t k) const {
    const std::vector<Item>& b = buckets_[lowest_];
    return b.size() > k ? &b[b.size() - 1 - k] : nullptr;
  }
  Item pop() {
    while (buckets_[lowest_].empty()) ++lowest_;
    Item it = buckets_[lowest_].back();
    buckets_[lowest_].pop_back();
    --size_;
    return it;
  }

 private:
  std::vector<std::vector<Item>> buckets_;
  size_t lowest_ = 0, size_ = 0;
};

/// Batched passes: below this many triangles the engine runs strictly greedy from the start.
constexpr size_t kBatchMinTriangles = 20000;
/// Batched passes hand over to the strictly greedy queue this many faces above the target (or
/// at twice the target, if less): the last collapses decide the largest error, they are made
/// in exact order.
constexpr uint64_t kGreedyTailFaces = 20000;
/// Fitting: the weight of a vertex's own quadric against its samples' distances (1 = as much).
constexpr double kFitQuadric = 1.0;
/// Fitting: the weight of a vertex's distance to the input's tangent plane at its nearest
/// sample, against its samples' distances: the samples see the input's distance from the faces,
/// not the faces' distance from the input, which peaks at the vertices; this term lowers the
/// largest distance at about the same mean (bench_simplify measures both).
constexpr double kFitVertex = 0.3;
/// Collapses may not fold two faces at the moved vertex onto each other: the cosine of the
/// angle between their normals must stay above this (-0.9: a turn of 154 degrees). Such fins
/// make the largest distances of deep simplifications; the mean is not affected.
constexpr double kFoldCos = -0.9;
/// Spatial parts of a batched pass, above kPartMinVertices vertices: at least kParts, about one
/// per kVerticesPerPart vertices (small enough for a part's collapses to stay in cache), at
/// most kMaxParts (a power of two: kd halving). Their number depends on the mesh only, so the
/// result does not depend on the threads.
constexpr uint32_t kParts = 8, kMaxParts = 1024;
constexpr size_t kVerticesPerPart = 16384;
constexpr size_t kPartMinVertices = 50000;
/// A batched pass considers at most this fraction of its candidates (cheapest first).
constexpr double kBatchFraction = 0.5;

/// The second partition's cells start this fraction of a cell before the box.
constexpr double kCellShift = 0.5;

/// Batched passes: how many candidates ahead of the one being tried its data is fetched.
constexpr size_t kPrefetchAhead = 8;

/// Groups of candidate blocks the batch's counting sort runs in parallel over.
constexpr size_t kSortGroups = 16;

/// Where the engine's positions are relative to the caller's: (x - origin) * scale (see
/// Normalizing).
struct Frame {
  Vec3 origin = Vec3::Zero();
  double scale = 1;
};

class Engine {
 public:
  /// `input`: the caller's positions on entry (in the caller's frame: `frame` maps them).
  Engine(std::vector<Vec3>& P, std::vector<std::array<uint32_t, 3>>& T,
         const std::vector<uint8_t>& locked, const Limits& L, InputPoints input,
         const uint32_t* input_map = nullptr, const Frame& frame = {})
      : P_(P), T_(T), L_(L), nv_(P.size()), nt_(T.size()), frame_(frame), attr_map_(input_map) {
    // (fresh arrays, first written by both cores: see parallel_fill)
    const size_t nl = locked.size();
    parallel_fill(locked_, nv_, [&](size_t i) { return i < nl ? locked[i] : uint8_t(0); });
    parallel_fill(seam_, nv_, [&](size_t i) { return uint8_t(locked_[i] == 2); });
    parallel_fill(tri_alive_, nt_, [](size_t) { return uint8_t(1); });
    parallel_fill(mark_, nv_, [](size_t) { return 0u; });
    parallel_fill(stamp_, nv_, [](size_t) { return 0u; });
    parallel_fill(touched_, nv_, [](size_t) { return 0u; });
    build_lists();
    parallel_fill(vert_alive_, nv_, [&](size_t v) { return uint8_t(vt_off_[v + 1] > vt_off_[v]); });
    if (L_.fit_iterations > 0) {
      parallel_fill(parent_, nv_, [](size_t v) { return uint32_t(v); });
      if (input && input.size == nv_) {
        orig_ = input.data;
        orig_map_ = input_map;
      } else {
        orig_copy_.assign(P_.begin(), P_.end());
        orig_ = orig_copy_.data();
        frame_ = Frame{};  // (the copy is in the engine's frame)
      }
      used0_.assign(vert_alive_.begin(), vert_alive_.end());
    }
    faces_ = nt_;
    for (size_t v = 0; v < nv_; ++v) verts_ += vert_alive_[v];
    classify_edges();
    if (L_.lock_boundary)
      for (size_t v = 0; v < nv_; ++v)
        if (boundary_[v] && !locked_[v]) locked_[v] = 1;
    build_quadrics();
    if (L_.normal_deviation_deg > 0) {
      cones_.resize(nt_);
      for (uint32_t t = 0; t < nt_; ++t) cones_[t].axis = normal(t);
      dev_rad_ = L_.normal_deviation_deg * M_PI / 180.0;
    }
    if (L_.hausdorff > 0) {
      samples_.resize(nt_);
      for (uint32_t v = 0; v < nv_; ++v) {
        const Span ts = tris_of(v);
        if (ts.b != ts.e) samples_[*ts.b].push_back(P_[v]);
      }
    }
  }

  Output run(bool record, const std::function<bool()>& cancelled) {
    Output out;
    record_ = record;
    sample_every_ = std::max<uint64_t>(1, nt_ / 512);
    // Batched passes where the guards keep no per-face data (cones, samples need the
    // greedy's lists): the bulk of the collapses, cheapest first, without a queue.
    const bool batch =
        nt_ >= kBatchMinTriangles && L_.hausdorff == 0 && L_.normal_deviation_deg == 0;
    bool go_on = true;
    if (batch) {
      // (a collapse removes one vertex and about two faces: the tail is as long either way)
      const Goal stop =
          L_.target_vertices
              ? Goal{0, L_.target_vertices +
                            std::min<uint64_t>(L_.target_vertices, kGreedyTailFaces / 2)}
              : Goal{L_.target_faces + std::min<uint64_t>(L_.target_faces, kGreedyTailFaces), 0};
      make_parts();
      go_on = run_batched(out, stop, cancelled);
    }
    if (go_on && above(target())) {
      if (last_pass_ > 0) {  // the batches' candidates, made exact, seed the queue
        build_lists();
        refresh_candidates(last_pass_ + 1);
      }
      to_greedy_lists();
      run_greedy(out, cancelled);
    }
    if (record) {
      out.curve.error.push_back(out.max_error);
      out.curve.faces.push_back(faces_);
    }
    if (L_.fit_iterations > 0 && !cancelled_) fit(L_.fit_iterations);
    return finish(out);
  }

  /// Redo recorded collapses (see qem::replay). In runs of steps that touch each vertex at
  /// most once (as a batched pass does) on the compact lists, which stay valid for the
  /// vertices the run has not touched, rebuilt between runs; once runs get short (the greedy
  /// tail), on growing lists.
  Output replay(const std::vector<Step>& steps) {
    Output out;
    uint32_t run = 1;
    uint64_t in_run = 0;
    const uint64_t short_run = std::max<uint64_t>(64, nt_ / 256);
    for (const Step& st : steps) {
      if (!above(target()) || (L_.max_error > 0 && st.error > L_.max_error)) break;
      if (st.u >= nv_ || st.v >= nv_ || st.u == st.v || !vert_alive_[st.u] || !vert_alive_[st.v])
        throw std::logic_error("qem::replay: the steps were recorded on another input");
      if (!greedy_ && (touched_[st.u] == run || touched_[st.v] == run)) {
        build_lists();
        if (in_run < short_run) {
          to_greedy_lists();
        } else {
          ++run;
          in_run = 0;
        }
      }
      // (a locked vertex stays where it is to the bit, whatever frame the step went through)
      const Vec3 p = locked_[st.v] ? P_[st.v] : st.p;
      if (greedy_) {
        do_collapse(st.u, st.v, p);
      } else {
        touched_[st.u] = touched_[st.v] = run;
        faces_ -= collapse_batched(st.u, st.v, p);
        --verts_;
        ++in_run;
      }
      ++out.collapses;
      out.max_error = std::max<double>(out.max_error, st.error);
    }
    if (L_.fit_iterations > 0) fit(L_.fit_iterations);
    return finish(out);
  }

 private:
  /// Where a run stops: at or below `faces` faces, or if `vertices` is set, at or below that
  /// many live vertices (each collapse removes one).
  struct Goal {
    uint64_t faces = 0, vertices = 0;
  };
  Goal target() const { return {L_.target_faces, L_.target_vertices}; }
  bool above(const Goal& g) const { return g.vertices ? verts_ > g.vertices : faces_ > g.faces; }
  /// Collapses that cannot pass `g`, whatever they remove (at most two faces each).
  uint64_t safe_collapses(const Goal& g) const {
    if (!above(g)) return 0;
    return g.vertices ? verts_ - g.vertices : (faces_ - g.faces) / 2;
  }
  /// About the collapses it takes to reach `g`.
  uint64_t goal_collapses(const Goal& g) const {
    if (!above(g)) return 0;
    return g.vertices ? verts_ - g.vertices : (faces_ - g.faces + 1) / 2;
  }

  /// The best collapse of an edge: u goes, v stays at p.
  struct Cand {
    double cost = 0, error = 0;
    uint32_t u = 0, v = 0;
    Vec3 p;
  };
  /// A queue entry (small: the placement is computed again when it comes out on top).
  struct Item {
    double cost;
    uint32_t u, v, su, sv;
  };
  /// A batched pass's candidate: the collapse as evaluate() found it (still exact when it is
  /// applied: its vertices are untouched then; the placement is found again), its bucket.
  struct BItem {
    float error;  // rounded up: never below the collapse's error
    uint32_t u, v, bucket;
  };
  static float round_up(double x) {
    const float f = float(x);
    return double(f) < x ? std::nextafter(f, std::numeric_limits<float>::infinity()) : f;
  }
  struct Span {
    const uint32_t *b, *e;
    const uint32_t* begin() const { return b; }
    const uint32_t* end() const { return e; }
  };

  /// The triangles of w (dead ones included: check tri_alive_): the compact lists of the
  /// batched passes, or the greedy's growing lists.
  Span tris_of(uint32_t w) const {
    if (greedy_) {
      const std::vector<uint32_t>& l = vtris_[gslot_[w]];
      return {l.data(), l.data() + l.size()};
    }
    return {vt_.data() + vt_off_[w], vt_.data() + vt_off_[w + 1]};
  }

  /// Compact vertex -> live triangle lists (counting sort).
  /// (The two halves of the triangles are counted and filled at once, each with its own
  /// counters; the first half's triangles come first in every list: the serial order.)
  void build_lists() {
    const uint32_t mid = uint32_t(nt_ / 2);
    parallel_fill(vt_off_, nv_ + 1, [](size_t) { return 0u; });
    parallel_fill(fill_, nv_, [](size_t) { return 0u; });
    auto count = [&](uint32_t b, uint32_t e, uint32_t* n) {
      for (uint32_t t = b; t < e; ++t)
        if (tri_alive_[t])
          for (uint32_t v : T_[t]) ++n[v];
    };
    tbb::parallel_invoke([&] { count(0, mid, vt_off_.data() + 1); },
                         [&] { count(mid, uint32_t(nt_), fill_.data()); });
    // vt_off_[v + 1] holds v's count in the first half, fill_[v] in the second: offsets, and
    // where each half starts in each list
    fill2_.clear();
    fill2_.resize(nv_);  // (unwritten: every entry is written below)
    uint32_t run = 0;
    for (size_t v = 0; v < nv_; ++v) {
      const uint32_t a = vt_off_[v + 1], b = fill_[v];
      vt_off_[v] = run;
      fill2_[v] = run;
      fill_[v] = run + a;
      run += a + b;
    }
    vt_off_[nv_] = run;
    vt_.clear();
    vt_.resize(run);  // (unwritten: both halves' threads write every entry)
    auto put = [&](uint32_t b, uint32_t e, uint32_t* at) {
      for (uint32_t t = b; t < e; ++t)
        if (tri_alive_[t])
          for (uint32_t v : T_[t]) vt_[at[v]++] = t;
    };
    tbb::parallel_invoke([&] { put(0, mid, fill2_.data()); },
                         [&] { put(mid, uint32_t(nt_), fill_.data()); });
  }

  /// Switch to per-vertex growing lists of the live triangles (from the current compact
  /// lists), for the greedy queue.
  /// (One list per vertex that has triangles, through gslot_; slot 0 is the empty list of the
  /// others: the greedy tail touches few vertices, and a list per input vertex would be the
  /// largest array of the run.)
  void to_greedy_lists() {
    gslot_.assign(nv_, 0);
    size_t n = 1;
    for (uint32_t v = 0; v < nv_; ++v) n += vt_off_[v + 1] > vt_off_[v];
    vtris_.clear();
    vtris_.reserve(n);
    vtris_.emplace_back();
    for (uint32_t v = 0; v < nv_; ++v)
      if (vt_off_[v + 1] > vt_off_[v]) {
        gslot_[v] = uint32_t(vtris_.size());
        vtris_.emplace_back(vt_.begin() + vt_off_[v], vt_.begin() + vt_off_[v + 1]);
      }
    HugeVector<uint32_t>().swap(vt_);
    HugeVector<uint32_t>().swap(fill_);
    HugeVector<uint32_t>().swap(fill2_);
    greedy_ = true;
  }

  Vec3 normal(uint32_t t) const {
    const auto& x = T_[t];
    Vec3 n = (P_[x[1]] - P_[x[0]]).cross(P_[x[2]] - P_[x[0]]);
    const double l = n.norm();
    return l > 0 ? Vec3(n / l) : Vec3(0, 0, 0);
  }

  static uint64_t key(uint32_t a, uint32_t b) {
    return a < b ? (uint64_t(a) << 32 | b) : (uint64_t(b) << 32 | a);
  }

  /// Live triangles having both a and b.
  int shared_triangles(uint32_t a, uint32_t b) const {
    int n = 0;
    for (uint32_t t : tris_of(a))
      if (tri_alive_[t] && has(t, b)) ++n;
    return n;
  }

  /// Edge use counts: boundary (1) and non-manifold (>2) edges lock or constrain vertices.
  /// Each vertex looks at its own edges (in parallel, writing only its own flags); a boundary
  /// halfedge is listed by its tail.
  void classify_edges() {
    parallel_fill(boundary_, nv_, [](size_t) { return uint8_t(0); });
    constexpr uint32_t kBlock = 4096;
    const uint32_t nb = uint32_t((nv_ + kBlock - 1) / kBlock);
    std::vector<std::vector<std::pair<uint64_t, uint32_t>>> found(nb);
    tbb::parallel_for(uint32_t(0), nb, [&](uint32_t blk) {
      const uint32_t end = uint32_t(std::min<size_t>(nv_, size_t(blk + 1) * kBlock));
      // a's edges from its triangles' corners: (b, corner code, b follows a); an edge's
      // count of triangles is how often b appears
      std::vector<std::array<uint32_t, 3>> ends;
      for (uint32_t a = blk * kBlock; a < end; ++a) {
        ends.clear();
        for (uint32_t t : tris_of(a)) {
          if (!tri_alive_[t]) continue;
          const auto& x = T_[t];
          const uint32_t k = x[0] == a ? 0 : x[1] == a ? 1 : 2;
          ends.push_back({x[(k + 1) % 3], t * 3 + k, 1});
          ends.push_back({x[(k + 2) % 3], t * 3 + k, 0});
        }
        std::sort(ends.begin(), ends.end());
        for (size_t i = 0; i < ends.size();) {
          size_t j = i + 1;
          while (j < ends.size() && ends[j][0] == ends[i][0]) ++j;
          if (j - i == 1) {
            boundary_[a] = 1;
            if (ends[i][2]) found[blk].emplace_back(key(a, ends[i][0]), ends[i][1]);
          } else if (j - i > 2) {
            locked_[a] = 1;
          }
          i = j;
        }
      }
    });
    for (auto& f : found) boundary_edges_.insert(boundary_edges_.end(), f.begin(), f.end());
    std::sort(boundary_edges_.begin(), boundary_edges_.end());
  }

  bool is_boundary_edge(uint32_t a, uint32_t b) const {
    // Boundary edges only disappear with a vertex; a key search in the initial list, checked
    // against the live triangles, is exact.
    const uint64_t k = key(a, b);
    auto it = std::lower_bound(boundary_edges_.begin(), boundary_edges_.end(),
                               std::make_pair(k, uint32_t(0)));
    if (it != boundary_edges_.end() && it->first == k) return true;
    // boundary edges made by collapses along the boundary: count live triangles on the edge
    return shared_triangles(a, b) == 1;
  }

  bool has(uint32_t t, uint32_t v) const { return T_[t][0] == v || T_[t][1] == v || T_[t][2] == v; }

  void build_quadrics() {
    Q_.clear();
    Q_.resize(nv_);  // (unwritten: each vertex's quadric is written below, in parallel)
    if (L_.fit_iterations > 0) n0_.resize(nv_);  // (and its normal)
    // each vertex sums the planes of its triangles (in parallel, in list order)
    tbb::parallel_for(tbb::blocked_range<uint32_t>(0, uint32_t(nv_), 4096),
                      [&](const tbb::blocked_range<uint32_t>& r) {
                        for (uint32_t v = r.begin(); v != r.end(); ++v) {
                          Quadric q{};
                          Vec3 ns(0, 0, 0);
                          for (uint32_t t : tris_of(v)) {
                            const auto& x = T_[t];
                            Vec3 n = (P_[x[1]] - P_[x[0]]).cross(P_[x[2]] - P_[x[0]]);
                            ns += n;
                            const double area2 = n.norm();
                            if (area2 <= 0) continue;
                            n /= area2;
                            q.add_plane(n, -n.dot(P_[x[0]]), 0.5 * area2);
                          }
                          Q_[v] = q;
                          if (!n0_.empty()) {
                            const double l = ns.norm();
                            if (l > 0) ns /= l;
                            n0_[v] = {float(ns.x()), float(ns.y()), float(ns.z())};
                          }
                        }
                      });
    for (auto& [k, tk] : boundary_edges_) {
      const uint32_t t = tk / 3, c = tk % 3;
      const uint32_t a = T_[t][c], b = T_[t][(c + 1) % 3];
      const Vec3 e = P_[b] - P_[a];
      Vec3 m = e.cross(normal(t));
      const double l = m.norm();
      if (l <= 0) continue;
      m /= l;
      const double w = kBoundaryWeight * e.squaredNorm();
      Q_[a].add_plane(m, -m.dot(P_[a]), w);
      Q_[b].add_plane(m, -m.dot(P_[a]), w);
    }
  }

  /// Fit the surviving free vertices to the original surface: each original vertex is a
  /// sample, on the closest face around the vertex it was collapsed into; each free vertex
  /// moves to the least-squares position of the samples' distances along their faces' normals
  /// (the faces then straddle the surface instead of cutting under its curvature, which
  /// lowers the mean distance), regularized by its quadric and by its own distance to the
  /// input (to the tangent plane at the nearest sample: the surface's distance from the input
  /// is largest at its vertices, where the samples pull least). Moves that would flip a face
  /// are undone.
  void fit(unsigned iterations) {
    for (uint32_t x = 0; x < nv_; ++x) {  // representatives (path halving)
      uint32_t r = parent_[x];
      while (parent_[r] != r) r = parent_[r] = parent_[parent_[r]];
      parent_[x] = r;
    }
    build_lists();
    const bool was_greedy = greedy_;
    greedy_ = false;
    // the free vertices, numbered 0..n-1 through slot[] (touched_ is free again by now)
    std::vector<uint32_t> free_v;
    HugeVector<uint32_t>& slot = touched_;
    for (uint32_t v = 0; v < nv_; ++v) {
      slot[v] = ~0u;
      if (vert_alive_[v] && !locked_[v] && !boundary_[v]) {
        slot[v] = uint32_t(free_v.size());
        free_v.push_back(v);
      }
    }
    std::vector<Vec3> moved(free_v.size());
    auto after = [&](uint32_t x) -> const Vec3& { return slot[x] == ~0u ? P_[x] : moved[slot[x]]; };
    // each input vertex's face and barycentric coordinates there
    HugeVector<uint32_t> s_tri(nv_);            // (unwritten: each round writes all, in parallel)
    HugeVector<std::array<float, 2>> s_w(nv_);  // of corners 1 and 2 (corner 0: the rest)
    HugeVector<uint32_t> ts_off, ts;
    std::vector<uint32_t> live;
    for (uint32_t t = 0; t < nt_; ++t)
      if (tri_alive_[t]) live.push_back(t);
    std::vector<uint8_t> bad(live.size());
    for (unsigned it = 0; it < iterations; ++it) {
      tbb::parallel_for(tbb::blocked_range<uint32_t>(0, uint32_t(nv_), 4096),
                        [&](const tbb::blocked_range<uint32_t>& rg) {
                          for (uint32_t x = rg.begin(); x != rg.end(); ++x) {
                            s_tri[x] = ~0u;
                            if (!used0_[x]) continue;
                            double best = std::numeric_limits<double>::infinity(), w[3];
                            const Vec3 o = orig(x);
                            auto look = [&](uint32_t t) {
                              const auto& c = T_[t];
                              const double d =
                                  closest_point_barycentric(o, P_[c[0]], P_[c[1]], P_[c[2]], w);
                              if (d < best)
                                best = d, s_tri[x] = t, s_w[x] = {float(w[1]), float(w[2])};
                            };
                            for (uint32_t t : tris_of(parent_[x])) look(t);
                          }
                        });
      // samples per triangle
      ts_off.assign(nt_ + 1, 0);
      for (uint32_t x = 0; x < nv_; ++x)
        if (s_tri[x] != ~0u) ++ts_off[s_tri[x] + 1];
      for (size_t t = 0; t < nt_; ++t) ts_off[t + 1] += ts_off[t];
      ts.resize(ts_off[nt_]);
      {
        HugeVector<uint32_t> fill(ts_off.begin(), ts_off.end() - 1);
        for (uint32_t x = 0; x < nv_; ++x)
          if (s_tri[x] != ~0u) ts[fill[s_tri[x]]++] = x;
      }
      tbb::parallel_for(
          tbb::blocked_range<uint32_t>(0, uint32_t(free_v.size()), 1024),
          [&](const tbb::blocked_range<uint32_t>& rg) {
            for (uint32_t i = rg.begin(); i != rg.end(); ++i) {
              const uint32_t v = free_v[i];
              moved[i] = P_[v];
              double M[6] = {0, 0, 0, 0, 0, 0};  // xx xy xz yy yz zz
              Vec3 g(0, 0, 0);
              double ns = 0, near_d = std::numeric_limits<double>::infinity();
              uint32_t near = ~0u;  // the sample nearest to v
              for (uint32_t t : tris_of(v)) {
                const auto& c = T_[t];
                const Vec3 n = normal(t);
                const int k = c[0] == v ? 0 : c[1] == v ? 1 : 2;
                for (uint32_t j = ts_off[t]; j < ts_off[t + 1]; ++j) {
                  const uint32_t x = ts[j];
                  const double w1 = s_w[x][0], w2 = s_w[x][1], w0 = 1 - w1 - w2;
                  // relative to corner 0: the weights' rounding scales edges, not positions
                  const Vec3 q = P_[c[0]] + w1 * (P_[c[1]] - P_[c[0]]) + w2 * (P_[c[2]] - P_[c[0]]);
                  const double a = k == 0 ? w0 : k == 1 ? w1 : w2, r = n.dot(orig(x) - q);
                  M[0] += a * a * n.x() * n.x(), M[1] += a * a * n.x() * n.y();
                  M[2] += a * a * n.x() * n.z(), M[3] += a * a * n.y() * n.y();
                  M[4] += a * a * n.y() * n.z(), M[5] += a * a * n.z() * n.z();
                  g += a * r * n;
                  ns += a * a;
                  const double dv = (orig(x) - P_[v]).squaredNorm();
                  if (dv < near_d) near_d = dv, near = x;
                }
              }
              // and the vertex itself near the input (the other direction of the distance,
              // which the samples do not see): its distance to the input's tangent plane at
              // the nearest of its faces' samples
              if (near != ~0u) {
                const Vec3 n(n0_[near][0], n0_[near][1], n0_[near][2]);
                const double w = kFitVertex * ns, r = n.dot(orig(near) - P_[v]);
                M[0] += w * n.x() * n.x(), M[1] += w * n.x() * n.y();
                M[2] += w * n.x() * n.z(), M[3] += w * n.y() * n.y();
                M[4] += w * n.y() * n.z(), M[5] += w * n.z() * n.z();
                g += w * r * n;
              }
              const double tr = M[0] + M[3] + M[5];
              if (!(tr > 0) || !(Q_[v].w > 0)) continue;
              // and the vertex's own quadric (its distance to the planes it stands
              // for), weighted as much as the samples
              const double beta = kFitQuadric * ns / Q_[v].w;
              const double* q = Q_[v].a;
              const Vec3 pv = P_[v];
              const Vec3 qg(q[0] * pv.x() + q[1] * pv.y() + q[2] * pv.z() + q[3],
                            q[1] * pv.x() + q[4] * pv.y() + q[5] * pv.z() + q[6],
                            q[2] * pv.x() + q[5] * pv.y() + q[7] * pv.z() + q[8]);
              g -= beta * qg;
              Eigen::Matrix3d A;
              const double lam = 1e-6 * tr;
              A << M[0] + beta * q[0] + lam, M[1] + beta * q[1], M[2] + beta * q[2],
                  M[1] + beta * q[1], M[3] + beta * q[4] + lam, M[4] + beta * q[5],
                  M[2] + beta * q[2], M[4] + beta * q[5], M[5] + beta * q[7] + lam;
              const Eigen::Vector3d d = A.ldlt().solve(Eigen::Vector3d(g.x(), g.y(), g.z()));
              if (d.allFinite()) moved[i] = P_[v] + Vec3(d.x(), d.y(), d.z());
            }
          });
      // undo the moves around faces that would flip (or turn by 60 degrees or more), until
      // none does; then apply
      // (each round undoes at least one move for good, so this ends)
      for (bool any = true; any;) {
        tbb::parallel_for(tbb::blocked_range<size_t>(0, live.size(), 8192),
                          [&](const tbb::blocked_range<size_t>& rg) {
                            for (size_t i = rg.begin(); i != rg.end(); ++i) {
                              const auto& c = T_[live[i]];
                              const Vec3 n0 = (P_[c[1]] - P_[c[0]]).cross(P_[c[2]] - P_[c[0]]);
                              const Vec3 n1 =
                                  (after(c[1]) - after(c[0])).cross(after(c[2]) - after(c[0]));
                              bad[i] = !(n0.dot(n1) > 0.5 * n0.norm() * n1.norm());
                            }
                          });
        any = false;
        for (size_t i = 0; i < live.size(); ++i)
          if (bad[i])
            for (uint32_t x : T_[live[i]])
              if (slot[x] != ~0u && moved[slot[x]] != P_[x]) moved[slot[x]] = P_[x], any = true;
      }
      for (size_t i = 0; i < free_v.size(); ++i) P_[free_v[i]] = moved[i];
    }
    greedy_ = was_greedy;
  }

  Output& finish(Output& out) {
    out.faces = faces_;
    out.vertex_alive.assign(vert_alive_.begin(), vert_alive_.end());
    out.face_alive.assign(tri_alive_.begin(), tri_alive_.end());
    return out;
  }

  /// Count a collapse done (and sample the error curve, and record the step).
  void note_collapse(Output& out, const Cand& c) {
    if (record_) out.steps.push_back(Step{c.p, c.u, c.v, c.error});
    ++out.collapses;
    out.max_error = std::max(out.max_error, c.error);
    if (record_ && ++since_sample_ >= sample_every_) {
      since_sample_ = 0;
      out.curve.error.push_back(out.max_error);
      out.curve.faces.push_back(faces_);
    }
  }

  /// The candidates of a batched pass, in blocks of vertices (an edge sits in the block of the
  /// vertex it was costed from). In the first pass every edge once (from its lower vertex); later,
  /// those of the last pass whose vertices it did not touch (still exact), and the edges around the
  /// vertices it touched, evaluated again (an edge of two, from the lower one). The lists must
  /// be current.
  void refresh_candidates(uint32_t pass) {
    constexpr uint32_t kBlock = 4096;
    const uint32_t nb = uint32_t((nv_ + kBlock - 1) / kBlock);
    blocks_.resize(nb);
    const uint32_t last_pass = pass - 1;
    tbb::parallel_for(uint32_t(0), nb, [&](uint32_t blk) {
      std::vector<BItem>& out_b = blocks_[blk];
      const uint32_t end = uint32_t(std::min<size_t>(nv_, size_t(blk + 1) * kBlock));
      if (pass == 1) {  // about one edge per two triangle corners (E = 3F/2 for 3F corners)
        out_b.clear();
        out_b.reserve((vt_off_[end] - vt_off_[blk * kBlock]) / 2 + 64);
      } else
        out_b.erase(std::remove_if(out_b.begin(), out_b.end(),
                                   [&](const BItem& it) {
                                     return touched_[it.u] == last_pass ||
                                            touched_[it.v] == last_pass;
                                   }),
                    out_b.end());
      std::vector<uint32_t> nbr;
      for (uint32_t a = blk * kBlock; a < end; ++a) {
        if (!vert_alive_[a] || (pass > 1 && touched_[a] != last_pass)) continue;
        nbr.clear();
        auto wanted = [&](uint32_t x) {
          return pass == 1 ? x > a : (x != a && (touched_[x] != last_pass || x > a));
        };
        if (!boundary_[a] && !locked_[a]) {
          // all of a's edges have two triangles (else it would be a boundary or locked
          // vertex), consistently oriented: each neighbour follows a in exactly one
          for (uint32_t t : tris_of(a))
            if (tri_alive_[t]) {
              const auto& x = T_[t];
              const uint32_t nx = x[0] == a ? x[1] : x[1] == a ? x[2] : x[0];
              if (wanted(nx)) nbr.push_back(nx);
            }
          std::sort(nbr.begin(), nbr.end());
        } else {
          for (uint32_t t : tris_of(a))
            if (tri_alive_[t])
              for (uint32_t x : T_[t])
                if (wanted(x)) nbr.push_back(x);
          std::sort(nbr.begin(), nbr.end());
          nbr.erase(std::unique(nbr.begin(), nbr.end()), nbr.end());
        }
        if (nbr.empty()) continue;
        // (the neighbours' data is read next, in a dependent chain: ask for it all at once)
        for (uint32_t x : nbr) prefetch_vertex(x);
        // (a's part of the volume cost, once for all its edges)
        const Quadric sa = L_.volume_cost ? star_volume(a) : Quadric{};
        Cand c;
        for (uint32_t x : nbr)
          if (evaluate(a, x, c, L_.volume_cost ? &sa : nullptr))
            out_b.push_back(
                BItem{round_up(c.error), c.u, c.v, uint32_t(BucketQueue<Item>::bucket(c.cost))});
      }
    });
  }

  /// Ask the memory for what costing an edge to x reads of x (its quadric, its flags, its
  /// triangle list), ahead of the dependent loads that need it.
  void prefetch_vertex(uint32_t x) const {
    const char* q = reinterpret_cast<const char*>(&Q_[x]);
    __builtin_prefetch(q);
    __builtin_prefetch(q + sizeof(Quadric) - 1);
    __builtin_prefetch(&vt_off_[x]);
    __builtin_prefetch(&P_[x]);
  }

  /// Batched passes: every edge's collapse costed (in parallel), the cheapest fraction sorted
  /// (log buckets, as the queue) and done in that order, skipping those whose vertices an
  /// earlier collapse of the pass touched (their costs are stale: the next pass has them). The
  /// checks run on the live mesh, so every collapse is as valid as a greedy one; only the
  /// order differs, within a pass. Returns false if stopped (error limit or cancelled).
  bool run_batched(Output& out, const Goal& stop, const std::function<bool()>& cancelled) {
    std::vector<uint32_t> hist;
    HugeVector<BItem> order;
    for (uint32_t pass = 1; above(stop); ++pass) {
      if (cancelled && cancelled()) {
        cancelled_ = true;
        return false;
      }
      if (pass > 1) build_lists();
      last_pass_ = pass;
      refresh_candidates(pass);
      auto& blocks = blocks_;
      size_t n = 0;
      for (const auto& b : blocks) n += b.size();
      if (n == 0) return true;
      // the cheapest: at most a fraction of the candidates, at most what the goal needs
      const size_t k = std::max<size_t>(
          1, std::min<size_t>(goal_collapses(stop), size_t(kBatchFraction * double(n))));
      constexpr size_t kBuckets = BucketQueue<Item>::kPerOctave * BucketQueue<Item>::kOctaves + 1;
      // a counting sort of the buckets up to `last` (stable: deterministic), in parallel over
      // groups of consecutive blocks: each group's histogram, then where each group starts in
      // each bucket, then each group places its own (the order of one serial sort)
      const size_t nbk = blocks.size(), groups = std::min<size_t>(nbk, kSortGroups);
      auto group_first = [&](size_t g) { return nbk * g / groups; };
      group_hist_.resize(groups);
      tbb::parallel_for(size_t(0), groups, [&](size_t g) {
        std::vector<uint32_t>& h = group_hist_[g];
        h.assign(kBuckets, 0);
        for (size_t b = group_first(g); b < group_first(g + 1); ++b)
          for (const BItem& it : blocks[b]) ++h[it.bucket];
      });
      hist.assign(kBuckets + 1, 0);  // hist[j + 1]: the count of bucket j
      for (size_t g = 0; g < groups; ++g)
        for (size_t j = 0; j < kBuckets; ++j) hist[j + 1] += group_hist_[g][j];
      size_t last = 0, cum = 0;
      while (last < kBuckets && cum + hist[last + 1] < k) cum += hist[++last];
      for (size_t i = 1; i <= last + 1; ++i) hist[i] += hist[i - 1];  // hist[j]: bucket j's start
      order.clear();
      order.resize(hist[last + 1]);       // (unwritten: every entry is placed below)
      for (size_t j = 0; j <= last; ++j)  // each group's start in each bucket
        for (size_t g = 0, at = hist[j]; g < groups; ++g) {
          const uint32_t c = group_hist_[g][j];
          group_hist_[g][j] = uint32_t(at);
          at += c;
        }
      tbb::parallel_for(size_t(0), groups, [&](size_t g) {
        std::vector<uint32_t>& at = group_hist_[g];
        for (size_t b = group_first(g); b < group_first(g + 1); ++b)
          for (const BItem& it : blocks[b])
            if (it.bucket <= last) order[at[it.bucket]++] = it;
      });
      // At most what cannot overshoot the stop, and up to the first over the error limit: the
      // pass then does not depend on the order the parts are applied in.
      bool stop_after = false;
      order.resize(std::min<size_t>(order.size(), std::max<uint64_t>(1, safe_collapses(stop))));
      if (L_.max_error > 0)
        for (size_t i = 0; i < order.size(); ++i)
          if (order[i].error > L_.max_error) {
            order.resize(i);
            stop_after = true;
            break;
          }
      // apply in order: in spatial parts on every core, each doing the collapses whose
      // neighbourhood lies in the part (so parts never touch the same data and the result
      // is the same whatever the threads), then the rest, in order
      const uint64_t done = apply_batch(order, pass, out);
      if (stop_after) return false;
      if (done == 0) return true;  // the greedy queue finds what is left, if anything
    }
    return true;
  }

  /// Spatial parts of the vertices for parallel batches (a median kd split of the positions).
  void make_parts() {
    part_.assign(nv_, 0);
    if (nv_ < kPartMinVertices) return;
    std::vector<uint32_t> ids;
    ids.reserve(nv_);
    for (uint32_t v = 0; v < nv_; ++v)
      if (vert_alive_[v]) ids.push_back(v);
    const size_t want = std::clamp<size_t>(nv_ / kVerticesPerPart, kParts, kMaxParts);
    uint32_t levels = 0;
    while ((size_t(1) << levels) < want) ++levels;
    // halve [a, b) at the median of its box's longest axis, `level` times; the halves in
    // parallel (the same parts as level by level: each range is split on its own)
    std::function<void(size_t, size_t, uint32_t, uint32_t)> split =
        [&](size_t a, size_t b, uint32_t level, uint32_t first) {
          if (level == 0) {
            for (size_t i = a; i < b; ++i) part_[ids[i]] = uint16_t(first);
            return;
          }
          BBox box;
          for (size_t i = a; i < b; ++i) box.add(P_[ids[i]]);
          int axis = 0;
          const Vec3 ext = box.max - box.min;
          if (ext.y() > ext[axis]) axis = 1;
          if (ext.z() > ext[axis]) axis = 2;
          const size_t mid = (a + b) / 2;
          std::nth_element(ids.begin() + a, ids.begin() + mid, ids.begin() + b,
                           [&](uint32_t x, uint32_t y) { return P_[x][axis] < P_[y][axis]; });
          tbb::parallel_invoke([&] { split(a, mid, level - 1, first); },
                               [&] { split(mid, b, level - 1, first + (1u << (level - 1))); });
        };
    split(0, ids.size(), levels, 0);
    parts_ = 1u << levels;
    // The second partition: square cells over the box's two longest axes, about as many as
    // the parts, their corner off the box's (the kd parts' borders are medians: the two sets
    // of borders cross, they do not run along each other).
    BBox box;
    for (uint32_t v : ids) box.add(P_[v]);
    const Vec3 ext = box.max - box.min;
    int ax[3] = {0, 1, 2};
    std::sort(ax, ax + 3, [&](int a, int b) { return ext[a] > ext[b]; });
    const double h = std::sqrt(std::max(ext[ax[0]] * ext[ax[1]], ext[ax[0]] * ext[ax[0]] * 1e-6) /
                               double(parts_));
    if (!(h > 0) || !std::isfinite(h)) return;
    const uint32_t nx = uint32_t(ext[ax[0]] / h) + 2, ny = uint32_t(ext[ax[1]] / h) + 2;
    if (uint64_t(nx) * ny > 65535) return;
    cells_ = nx * ny;
    cell_.assign(nv_, 0);
    tbb::parallel_for(uint32_t(0), uint32_t(nv_), [&](uint32_t v) {
      const double x = (P_[v][ax[0]] - box.min[ax[0]]) / h + kCellShift;
      const double y = (P_[v][ax[1]] - box.min[ax[1]]) / h + kCellShift;
      const uint32_t ix = uint32_t(std::clamp(x, 0.0, double(nx - 1)));
      const uint32_t iy = uint32_t(std::clamp(y, 0.0, double(ny - 1)));
      cell_[v] = uint16_t(ix + nx * iy);
    });
  }

  /// Every live triangle around u and v has all its vertices in part q of `part`.
  bool within(uint32_t u, uint32_t v, uint16_t q, const HugeVector<uint16_t>& part) const {
    for (uint32_t w : {u, v})
      for (uint32_t t : tris_of(w))
        if (tri_alive_[t])
          for (uint32_t x : T_[t])
            if (part[x] != q) return false;
    return true;
  }

  /// Try one candidate of a batch; the faces it removed (0: not done).
  uint32_t try_item(const BItem& it, uint32_t pass, uint32_t& epoch) {
    if (touched_[it.u] == pass || touched_[it.v] == pass) return 0;
    if (!vert_alive_[it.u] || !vert_alive_[it.v]) return 0;
    Cand c;
    if (!evaluate(it.u, it.v, c)) return 0;
    // (a volume cost changes when a neighbour collapses: the error may have grown)
    if (L_.max_error > 0 && c.error > L_.max_error) return 0;
    if (!collapse_ok(c.u, c.v, c.p, epoch)) return 0;
    touched_[c.u] = touched_[c.v] = pass;
    return collapse_batched(c.u, c.v, c.p);
  }

  /// Apply a batch (see run_batched); the collapses done.
  uint64_t apply_batch(const HugeVector<BItem>& order, uint32_t pass, Output& out) {
    // what each collapse did, in batch order: (index, faces removed); per part, per cell of
    // the second partition, then the rest
    std::vector<std::vector<std::pair<uint32_t, uint32_t>>> done(parts_ + cells_ + 1);
    auto& done_rest = done.back();
    if (parts_ > 1) {
      if (uint64_t(epoch_) + 2 * order.size() + 16 >= 0xfffffff0u) {
        std::fill(mark_.begin(), mark_.end(), 0);
        epoch_ = 0;
      }
      std::vector<std::vector<uint32_t>> deferred(parts_);
      std::vector<uint32_t> epochs(parts_, epoch_);
      std::vector<std::vector<uint32_t>> mine(parts_);  // batch indices by the part of u
      for (uint32_t i = 0; i < order.size(); ++i) mine[part_[order[i].u]].push_back(i);
      tbb::parallel_for(uint32_t(0), parts_, [&](uint32_t q) {
        const std::vector<uint32_t>& my = mine[q];
        for (size_t j = 0; j < my.size(); ++j) {
          // (the candidates are in cost order, scattered over the part: ask for the data of
          // one a few places ahead while this one is done)
          if (j + kPrefetchAhead < my.size()) {
            const BItem& ahead = order[my[j + kPrefetchAhead]];
            __builtin_prefetch(&touched_[ahead.u]);
            __builtin_prefetch(&touched_[ahead.v]);
            __builtin_prefetch(&vt_off_[ahead.u]);
            __builtin_prefetch(&vt_off_[ahead.v]);
          }
          if (j + kPrefetchAhead / 2 < my.size()) {  // (its offsets are in by now)
            const BItem& ahead = order[my[j + kPrefetchAhead / 2]];
            for (uint32_t w : {ahead.u, ahead.v}) {
              __builtin_prefetch(&vt_[vt_off_[w]]);
              __builtin_prefetch(&P_[w]);
              __builtin_prefetch(&Q_[w]);
            }
          }
          const uint32_t i = my[j];
          const BItem& it = order[i];
          const uint16_t pv = part_[it.v];
          if (pv == q && (touched_[it.u] == pass || touched_[it.v] == pass)) continue;
          if (pv != q || !within(it.u, it.v, uint16_t(q), part_)) {
            deferred[q].push_back(i);
            continue;
          }
          if (const uint32_t r = try_item(it, pass, epochs[q])) done[q].emplace_back(i, r);
        }
      });
      epoch_ = *std::max_element(epochs.begin(), epochs.end());
      std::vector<uint32_t> rest;
      for (auto& d : deferred) rest.insert(rest.end(), d.begin(), d.end());
      std::sort(rest.begin(), rest.end());
      if (cells_ > 1) {
        // the deferred, near the parts' borders, in the cells of the second partition (in
        // parallel again, in order within each), those near both borders after them
        // (the cells' epochs start above every mark the parts left)
        std::vector<std::vector<uint32_t>> mine2(cells_), deferred2(cells_);
        for (uint32_t i : rest) mine2[cell_[order[i].u]].push_back(i);
        std::vector<uint32_t> epochs2(cells_, epoch_);
        tbb::parallel_for(uint32_t(0), cells_, [&](uint32_t q) {
          for (uint32_t i : mine2[q]) {
            const BItem& it = order[i];
            if (touched_[it.u] == pass || touched_[it.v] == pass) continue;
            if (cell_[it.v] != q || !within(it.u, it.v, uint16_t(q), cell_)) {
              deferred2[q].push_back(i);
              continue;
            }
            if (const uint32_t r = try_item(it, pass, epochs2[q]))
              done[parts_ + q].emplace_back(i, r);
          }
        });
        epoch_ = *std::max_element(epochs2.begin(), epochs2.end());
        rest.clear();
        for (auto& d : deferred2) rest.insert(rest.end(), d.begin(), d.end());
        std::sort(rest.begin(), rest.end());
      }
      for (uint32_t i : rest)
        if (const uint32_t r = try_item(order[i], pass, epoch_)) done_rest.emplace_back(i, r);
    } else {
      for (uint32_t i = 0; i < order.size(); ++i)
        if (const uint32_t r = try_item(order[i], pass, epoch_)) done_rest.emplace_back(i, r);
    }
    // count them in batch order (the parts' runs interleaved as one), then the deferred
    uint64_t n = 0;
    if (!record_) {  // no curve: the counts are enough
      for (const auto& d : done)
        for (auto [i, r] : d) {
          faces_ -= r;
          --verts_;
          out.max_error = std::max<double>(out.max_error, order[i].error);
        }
      for (const auto& d : done) n += d.size();
      out.collapses += n;
      return n;
    }
    // (a sequence that redoes the pass: the parts' collapses, the cells', the rest; the parts
    // (and the cells) are independent of each other, so each phase's in batch order)
    std::vector<std::pair<uint32_t, uint32_t>> all;
    for (uint32_t q = 0; q < parts_; ++q) all.insert(all.end(), done[q].begin(), done[q].end());
    std::sort(all.begin(), all.end());
    const size_t cells_from = all.size();
    for (uint32_t q = 0; q < cells_; ++q)
      all.insert(all.end(), done[parts_ + q].begin(), done[parts_ + q].end());
    std::sort(all.begin() + cells_from, all.end());
    all.insert(all.end(), done_rest.begin(), done_rest.end());
    for (auto [i, r] : all) {
      faces_ -= r;
      --verts_;
      Cand c;
      c.error = order[i].error;
      // the one of the two that is gone went into the other, which stays where the collapse
      // put it for the rest of the pass (a touched vertex is not collapsed again in it)
      c.u = vert_alive_[order[i].u] ? order[i].v : order[i].u;
      c.v = c.u == order[i].u ? order[i].v : order[i].u;
      c.p = P_[c.v];
      note_collapse(out, c);
    }
    return all.size();
  }

  /// u -> v at p, without list maintenance (batched passes: the lists are rebuilt per pass;
  /// u's and v's lists are not used again in this pass).
  uint32_t collapse_batched(uint32_t u, uint32_t v, const Vec3& p) {
    uint32_t removed = 0;
    for (uint32_t t : tris_of(u)) {
      if (!tri_alive_[t]) continue;
      if (has(t, v)) {
        tri_alive_[t] = 0;
        ++removed;
      } else {
        for (auto& x : T_[t])
          if (x == u) x = v;
      }
    }
    absorb(u, v, p);
    return removed;
  }

  /// The vertex state of a collapse u -> v at p (u's triangles already rewired or removed).
  void absorb(uint32_t u, uint32_t v, const Vec3& p) {
    vert_alive_[u] = 0;
    if (!parent_.empty()) parent_[u] = v;
    P_[v] = p;
    Q_[v] += Q_[u];
    boundary_[v] = boundary_[v] || boundary_[u];
    ++stamp_[v];
  }

  /// Strictly greedy: a priority queue of edge collapses, updated around each collapse.
  void run_greedy(Output& out, const std::function<bool()>& cancelled) {
    if (last_pass_ > 0) {  // the batched passes' candidates
      for (auto& b : blocks_) {
        for (const BItem& it : b)
          heap_.push_bucket(it.bucket, Item{0, it.u, it.v, stamp_[it.u], stamp_[it.v]});
        std::vector<BItem>().swap(b);
      }
    } else {  // every edge once
      Cand c;
      std::vector<uint32_t> nbr;
      for (uint32_t a = 0; a < nv_; ++a) {
        if (!vert_alive_[a]) continue;
        nbr.clear();
        for (uint32_t t : tris_of(a))
          for (uint32_t x : T_[t])
            if (x > a) nbr.push_back(x);
        std::sort(nbr.begin(), nbr.end());
        nbr.erase(std::unique(nbr.begin(), nbr.end()), nbr.end());
        for (uint32_t x : nbr)
          if (evaluate(a, x, c)) heap_.push(Item{c.cost, c.u, c.v, stamp_[c.u], stamp_[c.v]});
      }
    }
    uint64_t since_poll = 0;
    while (!heap_.empty() && above(target())) {
      if (cancelled && ++since_poll >= 4096) {
        since_poll = 0;
        if (cancelled()) {
          cancelled_ = true;
          break;
        }
      }
      const Item it = heap_.pop();
      if (const Item* next = heap_.ahead(kPrefetchAhead / 2))  // (in cost order: scattered)
        for (uint32_t w : {next->u, next->v}) {
          __builtin_prefetch(&stamp_[w]);
          __builtin_prefetch(&gslot_[w]);
          __builtin_prefetch(&P_[w]);
          __builtin_prefetch(&Q_[w]);
        }
      if (!vert_alive_[it.u] || !vert_alive_[it.v] || stamp_[it.u] != it.su ||
          stamp_[it.v] != it.sv)
        continue;
      Cand c;
      if (!evaluate(it.u, it.v, c)) continue;
      // a memoryless cost grows when a neighbour collapses: an entry that has become dearer
      // goes back into the queue at its new cost
      if (L_.volume_cost && BucketQueue<Item>::bucket(c.cost) > heap_.lowest() + 1) {
        heap_.push(Item{c.cost, c.u, c.v, stamp_[c.u], stamp_[c.v]});
        continue;
      }
      if (L_.max_error > 0 && c.error > L_.max_error) break;
      if (!collapse_ok(c.u, c.v, c.p)) continue;
      do_collapse(c.u, c.v, c.p);
      note_collapse(out, c);
    }
  }

  /// Push the best collapse of edge (a, b), if one is allowed (`star_a`: see evaluate()).
  void push_edge(uint32_t a, uint32_t b, const Quadric* star_a = nullptr) {
    Cand best;
    if (!evaluate(a, b, best, star_a)) return;
    heap_.push(Item{best.cost, best.u, best.v, stamp_[best.u], stamp_[best.v]});
  }

  /// The best allowed collapse of edge (a, b); false if none is allowed.
  /// `star_a`: star_volume(a) (volume cost), if the caller has it.
  bool evaluate(uint32_t a, uint32_t b, Cand& best, const Quadric* star_a = nullptr) const {
    if (a == b || !vert_alive_[a] || !vert_alive_[b]) return false;
    const bool la = locked_[a], lb = locked_[b];
    if (la && lb) return false;
    const bool ba = boundary_[a], bb = boundary_[b];
    // (the edges no collapse is allowed on, before any work: a boundary - interior edge whose
    // interior vertex is locked, an edge between boundary vertices that is not a boundary edge)
    if (ba != bb ? locked_[ba ? b : a] != 0 : ba && !is_boundary_edge(a, b)) return false;
    Quadric q = Q_[a];
    q += Q_[b];
    // what the collapse is placed by: the volume quadric plus k times the input quadric (or
    // the input quadric); costed by the same, each part rounded up to 0 (a part's rounding
    // must not make a collapse cheaper than one that changes nothing)
    double k = 0;
    Quadric vq, c;
    if (L_.volume_cost) {
      vq = volume_quadric(a, b, star_a);
      k = q.w > 0 ? (ba || bb ? kVolumeMemoryBoundary : kVolumeMemory) *
                        (vq.a[0] + vq.a[4] + vq.a[7]) / q.w
                  : 0.0;
      for (int i = 0; i < 10; ++i) c.a[i] = vq.a[i] + k * q.a[i];
    }
    best.cost = std::numeric_limits<double>::infinity();
    double best_q = 0;  // the input quadric at the best placement
    auto consider = [&](uint32_t u, uint32_t v, const Vec3& p) {
      const double qe = q.eval(p);
      const double e = L_.volume_cost ? std::max(0.0, vq.eval(p)) + k * std::max(0.0, qe) : qe;
      if (e < best.cost) {
        best.cost = e;
        best_q = qe;
        best.u = u;
        best.v = v;
        best.p = p;
      }
    };
    if (ba != bb) {  // boundary - interior: the interior one goes onto the boundary one
      const uint32_t keep = ba ? a : b, go = ba ? b : a;
      consider(go, keep, P_[keep]);
    } else if (la || lb) {
      const uint32_t keep = la ? a : b, go = la ? b : a;
      consider(go, keep, P_[keep]);
    } else {
      Vec3 opt;
      if ((L_.volume_cost ? c : q).optimum(opt)) {
        consider(a, b, opt);
      } else {
        consider(a, b, P_[b]);
        consider(b, a, P_[a]);
        consider(a, b, 0.5 * (P_[a] + P_[b]));
      }
    }
    if (!std::isfinite(best.cost)) return false;
    best.error = q.w > 0 ? std::sqrt(std::max(0.0, best_q) / q.w) : 0.0;
    if (L_.attributes && L_.attribute_weight > 0) {  // (the same for every placement)
      const float* x = attribute(a);
      const float* y = attribute(b);
      double d2 = 0;
      for (uint32_t i = 0; i < L_.attribute_dim; ++i) d2 += double(x[i] - y[i]) * (x[i] - y[i]);
      const double pen = L_.attribute_weight * L_.attribute_weight * d2 * q.w;
      if (std::isfinite(pen)) best.cost += L_.volume_cost ? k * pen : pen;
    }
    return true;
  }

  /// The caller's attributes of engine vertex `v` (Limits::attributes).
  const float* attribute(uint32_t v) const {
    return L_.attributes + size_t(L_.attribute_dim) * (attr_map_ ? attr_map_[v] : v);
  }

  /// The volume terms of a's live triangles, summed: the first part of volume_quadric(a, ...).
  Quadric star_volume(uint32_t a) const {
    VolumeSum s;
    for (uint32_t t : tris_of(a))
      if (tri_alive_[t]) s.add(P_[T_[t][0]], P_[T_[t][1]], P_[T_[t][2]]);
    return s.quadric();
  }

  /// The memoryless volume objective of collapsing edge (a, b) (Lindstrom-Turk), as a
  /// quadric in the new position: for each live triangle around a or b, (N.p - N.x0)^2 with
  /// N = (x1 - x0) x (x2 - x0), six times the volume the triangle sweeps when its corner
  /// moves to p, squared. (evaluate() adds kVolumeMemory of the edge's input quadric in the
  /// same units, its mean squared distance times the sum of |N|^2: the pull towards the
  /// input surface that keeps a long run of collapses from drifting.)
  /// `star_a`: star_volume(a), if the caller has it (the same sums: the result is the same
  /// bit for bit).
  Quadric volume_quadric(uint32_t a, uint32_t b, const Quadric* star_a = nullptr) const {
    VolumeSum s(star_a ? *star_a : star_volume(a));
    for (uint32_t t : tris_of(b))
      if (tri_alive_[t] && !has(t, a)) s.add(P_[T_[t][0]], P_[T_[t][1]], P_[T_[t][2]]);
    return s.quadric();
  }

  /// A face of a fan around a vertex that moves (collapse_ok).
  struct FanFace {
    uint32_t after, before;  // the corners after and before the centre
    int side;                // the fan it was in before (a collapse joins two)
    Vec3 n, n_old;           // unit normals after and before the move
  };
  /// Two faces of the fan sharing an edge at the centre turn back on each other after the move
  /// (their normals' cosine below kFoldCos), more than any two did before.
  static bool folds(const std::vector<FanFace>& fan) {
    double new_min = 1, old_min = 1;
    for (const FanFace& a : fan)
      for (const FanFace& b : fan)
        if (a.after == b.before) {
          new_min = std::min(new_min, a.n.dot(b.n));
          if (a.side == b.side) old_min = std::min(old_min, a.n_old.dot(b.n_old));
        }
    return new_min < kFoldCos && new_min < old_min;
  }

  static double aspect(const Vec3& a, const Vec3& b, const Vec3& c) {
    const double l =
        std::max({(b - a).squaredNorm(), (c - b).squaredNorm(), (a - c).squaredNorm()});
    const double area = 0.5 * (b - a).cross(c - a).norm();
    return area > 0 ? l * std::sqrt(3.0) / (4 * area) : std::numeric_limits<double>::infinity();
  }

  /// Link condition, normal flips, and the optional guards, for u -> v at p.
  bool collapse_ok(uint32_t u, uint32_t v, const Vec3& p) { return collapse_ok(u, v, p, epoch_); }
  /// The same with the caller's epoch counter (parts applied in parallel mark only their own
  /// vertices: one mark array serves them all).
  bool collapse_ok(uint32_t u, uint32_t v, const Vec3& p, uint32_t& epoch) {
    // neighbours of u and v, counted with epoch marks (no sorting)
    if (epoch >= 0xfffffff0u) {
      std::fill(mark_.begin(), mark_.end(), 0);
      epoch = 0;
    }
    const uint32_t eu = ++epoch;
    int shared = 0;
    size_t n_u = 0, n_v = 0;
    for (uint32_t t : tris_of(u)) {
      if (!tri_alive_[t]) continue;
      if (has(t, v)) ++shared;
      for (uint32_t x : T_[t])
        if (x != u && mark_[x] != eu) mark_[x] = eu, ++n_u;
    }
    if (shared == 0) return false;
    const uint32_t ev = ++epoch;  // second mark: seen from v (and from u, if == eu before)
    int common = 0;
    for (uint32_t t : tris_of(v)) {
      if (!tri_alive_[t]) continue;
      for (uint32_t x : T_[t]) {
        if (x == v || mark_[x] == ev) continue;
        if (mark_[x] == eu) ++common;
        mark_[x] = ev;
        ++n_v;
      }
    }
    if (common != shared) return false;  // would pinch the surface (link condition)
    if (boundary_[u] && boundary_[v]) {
      if (shared != 1) return false;
      // (the link condition with the boundary's virtual vertex:) the edge's triangle with its
      // other two edges on a boundary too is all that is left of its component, or hangs by its
      // corners: collapsing the edge would remove it (a closed component keeps a tetrahedron)
      for (uint32_t t : tris_of(u))
        if (tri_alive_[t] && has(t, v)) {
          const auto& x = T_[t];
          const uint32_t w = x[0] != u && x[0] != v ? x[0] : x[1] != u && x[1] != v ? x[1] : x[2];
          if (is_boundary_edge(u, w) && is_boundary_edge(v, w)) return false;
          break;
        }
    }
    if (L_.max_valence) {
      // valence of v after: neighbours of both, minus u and v, minus merged duplicates
      const size_t val = n_u + n_v - common - 2;
      if (val > L_.max_valence) return false;
    }
    // the triangles that stay, with u or v moved to p
    double worst_before = 0;
    static thread_local std::vector<FanFace> fan;  // (parts run this at once)
    fan.clear();
    for (int side = 0; side < 2; ++side) {
      const uint32_t w = side == 0 ? u : v;
      for (uint32_t t : tris_of(w)) {
        if (!tri_alive_[t] || (side == 0 && has(t, v)) || (side == 1 && has(t, u))) continue;
        const auto& x = T_[t];
        if (side == 0 && seam_[v]) {
          // u's triangle becomes one of v and its two other corners: not three seam vertices
          int s = 0;
          for (uint32_t y : x) s += (y == u) ? 1 : seam_[y];
          if (s == 3) return false;
        }
        Vec3 q[3];
        for (int k = 0; k < 3; ++k) q[k] = (x[k] == w) ? p : P_[x[k]];
        const Vec3 n_old = (P_[x[1]] - P_[x[0]]).cross(P_[x[2]] - P_[x[0]]);
        const Vec3 n_new = (q[1] - q[0]).cross(q[2] - q[0]);
        const double ln = n_new.norm(), lo = n_old.norm();
        if (ln <= 1e-300 || n_old.dot(n_new) <= 1e-6 * lo * ln) return false;  // flip
        {  // the fan's edges at the moved vertex: (corner after it, corner before it)
          // (lo > 0 here: the flip test passed)
          const int k = x[0] == w ? 0 : x[1] == w ? 1 : 2;
          fan.push_back({x[(k + 1) % 3], x[(k + 2) % 3], side, n_new / ln, n_old / lo});
        }
        if (L_.aspect_ratio > 0) {
          const double before = aspect(P_[x[0]], P_[x[1]], P_[x[2]]);
          worst_before = std::max(worst_before, before);
          const double after = aspect(q[0], q[1], q[2]);
          if (after > L_.aspect_ratio && after > worst_before) return false;
        }
        if (L_.edge_length > 0)
          for (int k = 0; k < 3; ++k)
            if ((q[k] - q[(k + 1) % 3]).norm() > L_.edge_length &&
                (x[k] == w || x[(k + 1) % 3] == w))
              return false;
        if (L_.normal_deviation_deg > 0) {
          Cone c = cones_[t];
          c.merge(Cone{n_new / ln, 0});
          for (uint32_t r : tris_of(u))
            if (tri_alive_[r] && has(r, v)) c.merge(cones_[r]);
          if (c.angle > dev_rad_) return false;
        }
      }
    }
    // no new fold: two faces of the new fan sharing an edge at the moved vertex may not turn
    // back on each other (normals' cosine below kFoldCos), unless two faces of the fans
    // before did as much (a fin of the input is not the collapse's doing)
    if (folds(fan)) return false;
    if (L_.hausdorff > 0 && !hausdorff_ok(u, v, p)) return false;
    return true;
  }

  /// Every sample of the faces around u and v stays within the limit of the new faces.
  bool hausdorff_ok(uint32_t u, uint32_t v, const Vec3& p) {
    new_faces_.clear();
    pts_.clear();
    for (int side = 0; side < 2; ++side) {
      const uint32_t w = side == 0 ? u : v;
      for (uint32_t t : tris_of(w)) {
        if (!tri_alive_[t]) continue;
        if (side == 1 && has(t, u)) continue;  // seen from u already
        pts_.insert(pts_.end(), samples_[t].begin(), samples_[t].end());
        if (has(t, u) && has(t, v)) continue;  // goes away
        std::array<Vec3, 3> q;
        for (int k = 0; k < 3; ++k) q[k] = (T_[t][k] == u || T_[t][k] == v) ? p : P_[T_[t][k]];
        new_faces_.push_back({t, q});
      }
    }
    const double lim2 = L_.hausdorff * L_.hausdorff;
    for (const Vec3& s : pts_) {
      double best = std::numeric_limits<double>::infinity();
      for (auto& [t, q] : new_faces_)
        best = std::min(best, point_triangle_distance2(s, q[0], q[1], q[2]));
      if (best > lim2) return false;
    }
    return true;
  }

  void do_collapse(uint32_t u, uint32_t v, const Vec3& p) {
    std::vector<Vec3> moved_samples;
    Cone removed_cone;
    bool have_removed_cone = false;
    if (gslot_[v] == 0) {  // a list of its own (before taking references into vtris_)
      gslot_[v] = uint32_t(vtris_.size());
      vtris_.emplace_back();
    }
    std::vector<uint32_t>& lv = vtris_[gslot_[v]];
    for (uint32_t t : vtris_[gslot_[u]]) {
      if (!tri_alive_[t]) continue;
      if (has(t, v)) {
        tri_alive_[t] = 0;
        --faces_;
        if (!samples_.empty()) {
          moved_samples.insert(moved_samples.end(), samples_[t].begin(), samples_[t].end());
          std::vector<Vec3>().swap(samples_[t]);
        }
        if (!cones_.empty()) {
          if (have_removed_cone)
            removed_cone.merge(cones_[t]);
          else
            removed_cone = cones_[t], have_removed_cone = true;
        }
      } else {
        for (auto& x : T_[t])
          if (x == u) x = v;
        lv.push_back(t);
      }
    }
    if (gslot_[u] != 0) std::vector<uint32_t>().swap(vtris_[gslot_[u]]);
    absorb(u, v, p);
    --verts_;
    // drop dead triangles from v's list; update cones and samples of the faces around v
    auto& vt = lv;
    vt.erase(std::remove_if(vt.begin(), vt.end(), [&](uint32_t t) { return !tri_alive_[t]; }),
             vt.end());
    if (!cones_.empty())
      for (uint32_t t : vt) {
        cones_[t].merge(Cone{normal(t), 0});
        if (have_removed_cone) cones_[t].merge(removed_cone);
      }
    if (!samples_.empty() && !vt.empty()) {
      for (uint32_t t : vt) {
        moved_samples.insert(moved_samples.end(), samples_[t].begin(), samples_[t].end());
        samples_[t].clear();
      }
      for (const Vec3& s : moved_samples) {
        uint32_t best_t = vt[0];
        double best = std::numeric_limits<double>::infinity();
        for (uint32_t t : vt) {
          const auto& x = T_[t];
          const double d = point_triangle_distance2(s, P_[x[0]], P_[x[1]], P_[x[2]]);
          if (d < best) best = d, best_t = t;
        }
        samples_[best_t].push_back(s);
      }
    }
    // new candidates around v
    nbr_.clear();
    for (uint32_t t : vt)
      for (uint32_t x : T_[t])
        if (x != v) nbr_.push_back(x);
    std::sort(nbr_.begin(), nbr_.end());
    nbr_.erase(std::unique(nbr_.begin(), nbr_.end()), nbr_.end());
    // (v's part of the volume cost, once for all its edges)
    const Quadric sv = L_.volume_cost ? star_volume(v) : Quadric{};
    for (uint32_t x : nbr_) push_edge(v, x, L_.volume_cost ? &sv : nullptr);
  }

  std::vector<Vec3>& P_;
  std::vector<std::array<uint32_t, 3>>& T_;
  const Limits L_;
  const size_t nv_, nt_;
  HugeVector<uint8_t> locked_, seam_, boundary_, tri_alive_, vert_alive_;
  HugeVector<uint32_t> stamp_, mark_, touched_;
  uint32_t epoch_ = 0;
  HugeVector<uint32_t> vt_off_, vt_, fill_, fill2_;  // compact lists (batched passes)
  std::vector<std::vector<uint32_t>> vtris_;         // growing lists (greedy), by gslot_
  HugeVector<uint32_t> gslot_;                       // each vertex's list in vtris_ (0: empty)
  bool greedy_ = false, record_ = false, cancelled_ = false;
  std::vector<std::vector<BItem>> blocks_;         // candidates of the batched passes
  std::vector<std::vector<uint32_t>> group_hist_;  // the batch sort's counts, per group of blocks
  uint32_t last_pass_ = 0;                         // the last batched pass (0: none)
  HugeVector<uint16_t> part_;                      // spatial part of each vertex (batched passes)
  uint32_t parts_ = 1;
  HugeVector<uint16_t> cell_;  // its cell in the second partition (batched passes), if cells_
  uint32_t cells_ = 0;
  uint64_t sample_every_ = 1, since_sample_ = 0;
  HugeVector<Quadric> Q_;
  HugeVector<std::array<float, 3>> n0_;  // the input's vertex normals (fitting)
  HugeVector<uint32_t> parent_;          // the vertex each removed vertex went into (fitting)
  const Vec3* orig_ = nullptr;          // the input positions (fitting): the caller's or orig_copy_
  const uint32_t* orig_map_ = nullptr;  // the caller's index of each vertex in orig_ (or none)
  /// Input position x, in the engine's frame.
  Vec3 orig(uint32_t x) const {
    return (orig_[orig_map_ ? orig_map_[x] : x] - frame_.origin) * frame_.scale;
  }
  Frame frame_;                         // of orig_
  const uint32_t* attr_map_ = nullptr;  // the caller's index of each vertex (or none)
  HugeVector<Vec3> orig_copy_;
  std::vector<uint8_t> used0_;  // vertices used by a triangle at the start (fitting)
  std::vector<std::pair<uint64_t, uint32_t>> boundary_edges_;
  std::vector<Cone> cones_;
  double dev_rad_ = 0;  // the deviation limit in radians
  std::vector<std::vector<Vec3>> samples_;
  BucketQueue<Item> heap_;
  uint64_t faces_ = 0;
  uint64_t verts_ = 0;  // live vertices (with a live triangle)
  std::vector<uint32_t> nbr_;
  std::vector<std::pair<uint32_t, std::array<Vec3, 3>>> new_faces_;
  std::vector<Vec3> pts_;
};

/// Renumbering: vertices per occupied grid cell (about), the finest grid (2^bits a side).
constexpr size_t kCellVertices = 64;
constexpr int kMaxCellBits = 7;

/// The engine's vertices renumbered in spatial order when the input numbers them far from it:
/// by the cell of a cubic grid each lies in, the cells in Morton (Z) order, the input order
/// kept within a cell; the triangles by the cell of their first corner. A collapse reads and
/// writes the data of a few neighbouring vertices: in a spatial order they share cache lines
/// and pages, in a random one every access is a miss (bench_simplify's shuffled scans, `1Ms`,
/// measure it). Two counting sorts, linear in the mesh.
class Renumbering {
 public:
  /// Renumber (the caller's vectors are emptied; restore() refills them).
  Renumbering(std::vector<Vec3>& points, std::vector<std::array<uint32_t, 3>>& tris,
              const std::vector<uint8_t>& locked) {
    const uint32_t nv = uint32_t(points.size()), nt = uint32_t(tris.size());
    constexpr uint32_t kUnused = ~0u;
    std::vector<uint32_t> cell(nv, kUnused);
    for (const auto& t : tris)
      for (uint32_t v : t) cell[v] = 0;
    BBox box;
    size_t n_used = 0;
    for (uint32_t v = 0; v < nv; ++v)
      if (cell[v] == 0) box.add(points[v]), ++n_used;
    // about kCellVertices vertices per occupied cell on a surface (cells ~ G^2)
    int bits = 1;
    while (bits < kMaxCellBits && (size_t(1) << (2 * (bits + 1))) * kCellVertices <= n_used) ++bits;
    const uint32_t g = 1u << bits;
    const Vec3 ext = box.max - box.min;
    const double side = std::max({ext.x(), ext.y(), ext.z(), 1e-300});
    const double scale = double(g) / side;
    tbb::parallel_for(tbb::blocked_range<uint32_t>(0, nv, 16384),
                      [&](const tbb::blocked_range<uint32_t>& r) {
                        for (uint32_t v = r.begin(); v != r.end(); ++v) {
                          if (cell[v] == kUnused) continue;
                          uint32_t c[3];
                          for (int k = 0; k < 3; ++k) {  // (a non-finite coordinate goes to cell 0)
                            const double d = (points[v][k] - box.min[k]) * scale;
                            c[k] = d > 0 ? (d < double(g - 1) ? uint32_t(d) : g - 1) : 0;
                          }
                          cell[v] = uint32_t(morton_code(c[0], c[1], c[2]));  // < 2^21
                        }
                      });
    const size_t n_cells = size_t(1) << (3 * bits);
    std::vector<uint32_t> start(n_cells + 1, 0);
    for (uint32_t v = 0; v < nv; ++v)
      if (cell[v] != kUnused) ++start[cell[v] + 1];
    for (size_t i = 0; i < n_cells; ++i) start[i + 1] += start[i];
    old_v_.resize(nv);
    new_v_.resize(nv);
    uint32_t unused_at = uint32_t(n_used);  // vertices no triangle uses: last, in input order
    {
      std::vector<uint32_t> at(start.begin(), start.end() - 1);
      for (uint32_t v = 0; v < nv; ++v) {
        const uint32_t i = cell[v] == kUnused ? unused_at++ : at[cell[v]]++;
        old_v_[i] = v;
        new_v_[v] = i;
      }
    }
    points_.resize(nv);
    locked_.resize(nv, 0);
    tbb::parallel_for(tbb::blocked_range<uint32_t>(0, nv, 16384),
                      [&](const tbb::blocked_range<uint32_t>& r) {
                        for (uint32_t i = r.begin(); i != r.end(); ++i) {
                          points_[i] = points[old_v_[i]];
                          if (old_v_[i] < locked.size()) locked_[i] = locked[old_v_[i]];
                        }
                      });
    std::vector<Vec3>().swap(points);
    // triangles by the cell of their first corner (stable)
    std::fill(start.begin(), start.end(), 0);
    for (const auto& t : tris) ++start[cell[t[0]] + 1];
    for (size_t i = 0; i < n_cells; ++i) start[i + 1] += start[i];
    old_t_.resize(nt);
    for (uint32_t t = 0; t < nt; ++t) old_t_[start[cell[tris[t][0]]]++] = t;
    std::vector<uint32_t>().swap(cell);
    tris_.resize(nt);
    tbb::parallel_for(tbb::blocked_range<uint32_t>(0, nt, 16384),
                      [&](const tbb::blocked_range<uint32_t>& r) {
                        for (uint32_t i = r.begin(); i != r.end(); ++i)
                          for (int k = 0; k < 3; ++k) tris_[i][k] = new_v_[tris[old_t_[i]][k]];
                      });
    std::vector<std::array<uint32_t, 3>>().swap(tris);
  }

  std::vector<Vec3>& points() { return points_; }
  std::vector<std::array<uint32_t, 3>>& triangles() { return tris_; }
  const std::vector<uint8_t>& locked() const { return locked_; }
  /// The input index of each new vertex.
  const uint32_t* input_index() const { return old_v_.data(); }

  /// Steps in input numbering (checked to be in range) to the engine's.
  std::vector<Step> to_new(const std::vector<Step>& steps) const {
    std::vector<Step> r(steps);
    for (Step& s : r) s.u = new_v_[s.u], s.v = new_v_[s.v];
    return r;
  }
  /// Done with to_new (its map is freed).
  void forget_new() { std::vector<uint32_t>().swap(new_v_); }

  /// The engine's result in input numbering, into the caller's vectors.
  void restore(std::vector<Vec3>& points, std::vector<std::array<uint32_t, 3>>& tris, Output& out) {
    const uint32_t nv = uint32_t(old_v_.size()), nt = uint32_t(old_t_.size());
    points.resize(nv);
    tris.resize(nt);
    std::vector<uint8_t> va(nv), fa(nt);
    tbb::parallel_invoke(
        [&] {
          for (uint32_t i = 0; i < nv; ++i) {
            points[old_v_[i]] = points_[i];
            va[old_v_[i]] = out.vertex_alive[i];
          }
        },
        [&] {
          for (uint32_t i = 0; i < nt; ++i) {
            for (int k = 0; k < 3; ++k) tris[old_t_[i]][k] = old_v_[tris_[i][k]];
            fa[old_t_[i]] = out.face_alive[i];
          }
        });
    std::vector<Vec3>().swap(points_);
    std::vector<std::array<uint32_t, 3>>().swap(tris_);
    out.vertex_alive.swap(va);
    out.face_alive.swap(fa);
    for (Step& s : out.steps) s.u = old_v_[s.u], s.v = old_v_[s.v];
  }

 private:
  std::vector<uint32_t> old_v_, new_v_, old_t_;
  std::vector<Vec3> points_;
  std::vector<std::array<uint32_t, 3>> tris_;
  std::vector<uint8_t> locked_;
};

/// Renumber meshes from this many vertices whose numbering is far from spatial: the median
/// spread of a triangle's vertex numbers (largest - smallest), from an even sample of
/// triangles, above kScatteredSpread (a scan-line order: about a line).
constexpr size_t kScatteredMinVertices = 65536;
constexpr uint32_t kScatteredSpread = 16384;

bool worth_renumbering(const std::vector<Vec3>& points,
                       const std::vector<std::array<uint32_t, 3>>& tris) {
  if (points.size() < kScatteredMinVertices || tris.empty()) return false;
  std::vector<uint32_t> spread;
  const size_t step = std::max<size_t>(1, tris.size() / 4096);
  for (size_t t = 0; t < tris.size(); t += step) {
    const auto& x = tris[t];
    spread.push_back(std::max({x[0], x[1], x[2]}) - std::min({x[0], x[1], x[2]}));
  }
  std::nth_element(spread.begin(), spread.begin() + spread.size() / 2, spread.end());
  return spread[spread.size() / 2] > kScatteredSpread;
}

/// Runs the engine on positions in a frame of its own: relative to the centre of their
/// bounding box when it lies farther from the origin than the box is wide (a georeferenced
/// scan: 5e6 m with detail in mm), and scaled by the power of two that brings the box's
/// largest side to [1, 2).
/// - The centre: the quadrics hold a plane's d^2 (2.5e13 there) and their values at a point
///   cancel down to the squared distance (1e-6): in absolute coordinates a collapse's error is
///   lost in rounding.
/// - The scale: the volume cost grows as the sixth power of the size and the queue's buckets
///   span 2^-220..2^220: a mesh in very small or very large units would have every cost in
///   one bucket, or overflow.
///   A power of two scales every number the engine computes exactly: a mesh of ordinary size
///   gives the same result bit for bit.
/// On the way out the positions, errors and recorded steps are put back in the caller's
/// frame, and the positions the run did not move are given back bit for bit.
class Normalizing {
 public:
  /// `input`: the caller's positions as they were on entry, if kept (else copied here, when
  /// moved).
  Normalizing(std::vector<Vec3>& points, const std::vector<std::array<uint32_t, 3>>& triangles,
              InputPoints input, const Limits& limits)
      : points_(points), limits_(limits) {
    // (of the vertices the triangles use: a stray point at the origin or far away, as scans
    // have, must not set the frame)
    std::vector<uint8_t> used(points.size(), 0);
    for (const auto& t : triangles)
      for (uint32_t v : t)
        if (v < used.size()) used[v] = 1;
    BBox box;
    for (size_t i = 0; i < points.size(); ++i)
      if (used[i] && points[i].allFinite()) box.add(points[i]);
    if (box.empty()) return;
    // (the largest extent and coordinate, not Euclidean norms: their squares would overflow
    // or underflow where this matters)
    const double size = (box.max - box.min).cwiseAbs().maxCoeff();
    const Vec3 c = 0.5 * box.min + 0.5 * box.max;
    if (c.cwiseAbs().maxCoeff() > size) c_ = c;
    if (size >= std::numeric_limits<double>::min() && std::isfinite(size))
      s_ = std::ldexp(1.0, -std::ilogb(size));
    if (c_ == Vec3::Zero() && s_ == 1) return;
    on_ = true;
    if (input && input.size == points.size()) {
      keep_ = input.data;
    } else {
      copy_ = points;
      keep_ = copy_.data();
    }
    for (Vec3& x : points) x = (x - c_) * s_;
    for (double* l : {&limits_.max_error, &limits_.edge_length, &limits_.hausdorff})
      if (*l > 0) *l = std::max(*l * s_, std::numeric_limits<double>::denorm_min());  // (on)
  }
  /// The limits in the engine's frame.
  const Limits& limits() const { return limits_; }
  /// The engine's frame, relative to the caller's (for the input positions it reads).
  Frame frame() const { return Frame{c_, s_}; }
  /// Steps as the engine takes them.
  std::vector<Step> to_engine(const std::vector<Step>& steps) const {
    std::vector<Step> r = steps;
    if (on_)
      for (Step& st : r) {
        st.p = (st.p - c_) * s_;
        st.error *= s_;
      }
    return r;
  }
  /// Back to the caller's frame: the points, the errors and the steps recorded.
  void restore(Output& out) {
    if (!on_) return;
    for (size_t i = 0; i < points_.size(); ++i) {
      const Vec3& k = keep_[i];
      points_[i] = points_[i] == Vec3((k - c_) * s_) ? k : Vec3(points_[i] / s_ + c_);
    }
    out.max_error /= s_;
    for (double& e : out.curve.error) e /= s_;
    for (Step& st : out.steps) {
      st.p = st.p / s_ + c_;
      st.error /= s_;
    }
  }

 private:
  std::vector<Vec3>& points_;
  Limits limits_;
  bool on_ = false;
  Vec3 c_ = Vec3::Zero();
  double s_ = 1;
  const Vec3* keep_ = nullptr;
  std::vector<Vec3> copy_;
};

/// simplify() on positions as they are.
Output simplify_here(std::vector<Vec3>& points, std::vector<std::array<uint32_t, 3>>& triangles,
                     const std::vector<uint8_t>& locked, const Limits& limits, bool record_curve,
                     const std::function<bool()>& cancelled, InputPoints input,
                     const Frame& frame) {
  if (worth_renumbering(points, triangles)) {
    Renumbering r(points, triangles, locked);
    r.forget_new();
    Output out;
    {
      Engine e(r.points(), r.triangles(), r.locked(), limits, input, r.input_index(), frame);
      out = e.run(record_curve, cancelled);
    }
    r.restore(points, triangles, out);
    return out;
  }
  Engine e(points, triangles, locked, limits, input, nullptr, frame);
  return e.run(record_curve, cancelled);
}

/// replay() on positions as they are.
Output replay_here(std::vector<Vec3>& points, std::vector<std::array<uint32_t, 3>>& triangles,
                   const std::vector<uint8_t>& locked, const Limits& limits,
                   const std::vector<Step>& steps, InputPoints input, const Frame& frame) {
  if (worth_renumbering(points, triangles)) {
    Renumbering r(points, triangles, locked);
    const std::vector<Step> mine = r.to_new(steps);
    r.forget_new();
    Output out;
    {
      Engine e(r.points(), r.triangles(), r.locked(), limits, input, r.input_index(), frame);
      out = e.replay(mine);
    }
    r.restore(points, triangles, out);
    return out;
  }
  Engine e(points, triangles, locked, limits, input, nullptr, frame);
  return e.replay(steps);
}

}  // namespace

Output simplify(std::vector<Vec3>& points, std::vector<std::array<uint32_t, 3>>& triangles,
                const std::vector<uint8_t>& locked, const Limits& limits, bool record_curve,
                const std::function<bool()>& cancelled, InputPoints input) {
  Normalizing rc(points, triangles, input, limits);
  Output out = simplify_here(points, triangles, locked, rc.limits(), record_curve, cancelled, input,
                             rc.frame());
  rc.restore(out);
  return out;
}

Output replay(std::vector<Vec3>& points, std::vector<std::array<uint32_t, 3>>& triangles,
              const std::vector<uint8_t>& locked, const Limits& limits,
              const std::vector<Step>& steps, InputPoints input) {
  for (const Step& s : steps)  // (before the caller's vectors are touched)
    if (s.u >= points.size() || s.v >= points.size())
      throw std::logic_error("qem::replay: the steps were recorded on another input");
  Normalizing rc(points, triangles, input, limits);
  Output out =
      replay_here(points, triangles, locked, rc.limits(), rc.to_engine(steps), input, rc.frame());
  rc.restore(out);
  return out;
}

}  // namespace meshpipe::qem
