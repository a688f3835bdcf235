// Quadric error metric edge collapse: M. Garland and P. S. Heckbert, "Surface Simplification
// Using Quadric Error Metrics", SIGGRAPH 1997 (area-weighted face quadrics, optimal placement
// by solving the 3x3 system, boundary constraint planes). The quality guards follow PMP's
// decimation (D. Sieger, M. Botsch, "The Polygon Mesh Processing Library", 2019, after
// Kobbelt, Campagna, Seidel 1998): normal cones for normal deviation, original vertices kept
// as samples on the faces for the Hausdorff guard, aspect ratio, edge length and valence.
#include "ops/simplify_qem.h"

#include "core/geometry.h"
#include "core/huge_alloc.h"

#include <tbb/parallel_sort.h>
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <queue>
#include <tuple>

namespace meshpipe::qem {

uint64_t Curve::faces_at(double e, uint64_t faces_before) const {
  // error[] is non-decreasing: the run stops at the first sample whose running max exceeds e.
  auto it = std::upper_bound(error.begin(), error.end(), e);
  if (it == error.begin()) return faces_before;
  return faces[(it - error.begin()) - 1];
}

namespace {

/// Symmetric 4x4 quadric as 10 coefficients, plus the weight (area) it stands for.
struct Quadric {
  double a[10] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0};  // xx xy xz xw yy yz yw zz zw ww
  double w = 0;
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
  /// The minimizer, if the system is well conditioned.
  bool optimum(Vec3& out) const {
    Eigen::Matrix3d A;
    A << a[0], a[1], a[2], a[1], a[4], a[5], a[2], a[5], a[7];
    const Eigen::Vector3d b(-a[3], -a[6], -a[8]);
    Eigen::LDLT<Eigen::Matrix3d> ldlt(A);
    if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return false;
    // reject nearly singular systems (flat or straight neighbourhoods): use the endpoints
    const Eigen::Vector3d d = ldlt.vectorD().cwiseAbs();
    if (d.minCoeff() <= 1e-10 * std::max(1e-300, d.maxCoeff())) return false;
    out = ldlt.solve(b);
    return out.allFinite();
  }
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
    int e;
    const double m = std::frexp(cost, &e);  // cost = m * 2^e, m in [0.5, 1)
    const double x = (double(e) - 1 + std::log2(2 * m) + kOctaves / 2) * kPerOctave;
    if (x < 1) return 1;
    return std::min<size_t>(size_t(x), size_t(kPerOctave) * kOctaves);
  }
  void push(const Item& it) {
    const size_t b = bucket(it.cost);
    buckets_[b].push_back(it);
    if (b < lowest_) lowest_ = b;
    ++size_;
  }
  bool empty() const { return size_ == 0; }
  size_t size() const { return size_; }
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

class Engine {
 public:
  Engine(std::vector<Vec3>& P, std::vector<std::array<uint32_t, 3>>& T,
         const std::vector<uint8_t>& locked, const Limits& L)
      : P_(P), T_(T), L_(L), nv_(P.size()), nt_(T.size()) {
    locked_.assign(locked.begin(), locked.end());
    locked_.resize(nv_, 0);
    seam_.assign(nv_, 0);
    for (size_t i = 0; i < nv_; ++i) seam_[i] = locked_[i] == 2;
    tri_alive_.assign(nt_, 1);
    mark_.assign(nv_, 0);
    vert_alive_.assign(nv_, 0);
    stamp_.assign(nv_, 0);
    vtris_.resize(nv_);
    for (uint32_t t = 0; t < nt_; ++t)
      for (uint32_t v : T_[t]) vtris_[v].push_back(t), vert_alive_[v] = 1;
    faces_ = nt_;
    classify_edges();
    build_quadrics();
    if (L_.normal_deviation_deg > 0) {
      cones_.resize(nt_);
      for (uint32_t t = 0; t < nt_; ++t) cones_[t].axis = normal(t);
      dev_rad_ = L_.normal_deviation_deg * M_PI / 180.0;
    }
    if (L_.hausdorff > 0) {
      samples_.resize(nt_);
      for (uint32_t v = 0; v < nv_; ++v)
        if (!vtris_[v].empty()) samples_[vtris_[v][0]].push_back(P_[v]);
    }
  }

  Output run(bool record, const std::function<bool()>& cancelled) {
    return run_greedy(record, cancelled);
  }

  /// Strictly greedy: a priority queue of edge collapses, updated around each collapse.
  Output run_greedy(bool record, const std::function<bool()>& cancelled) {
    {  // every edge once, heapified in one go
      HugeVector<Item> items;
      items.reserve(edges_.size());
      Cand c;
      for (uint64_t k : edges_)
        if (evaluate(uint32_t(k >> 32), uint32_t(k), c))
          items.push_back(Item{c.cost, c.u, c.v, stamp_[c.u], stamp_[c.v]});
      HugeVector<uint64_t>().swap(edges_);
      for (const Item& it : items) heap_.push(it);
    }
    Output out;
    uint64_t since_poll = 0, since_sample = 0;
    const uint64_t sample_every = std::max<uint64_t>(1, nt_ / 512);
    while (!heap_.empty() && faces_ > L_.target_faces) {
      if (cancelled && ++since_poll >= 4096) {
        since_poll = 0;
        if (cancelled()) break;
      }
      const Item it = heap_.pop();
      if (!vert_alive_[it.u] || !vert_alive_[it.v] || stamp_[it.u] != it.su ||
          stamp_[it.v] != it.sv)
        continue;
      Cand c;
      if (!evaluate(it.u, it.v, c)) continue;
      if (L_.max_error > 0 && c.error > L_.max_error) break;
      if (!collapse_ok(c.u, c.v, c.p)) continue;
      do_collapse(c.u, c.v, c.p);
      ++out.collapses;
      out.max_error = std::max(out.max_error, c.error);
      if (record && ++since_sample >= sample_every) {
        since_sample = 0;
        out.curve.error.push_back(out.max_error);
        out.curve.faces.push_back(faces_);
      }
    }
    if (record) {
      out.curve.error.push_back(out.max_error);
      out.curve.faces.push_back(faces_);
    }
    out.faces = faces_;
    out.vertex_alive.assign(vert_alive_.begin(), vert_alive_.end());
    out.face_alive.assign(tri_alive_.begin(), tri_alive_.end());
    return out;
  }

 private:
  /// The best collapse of an edge: u goes, v stays at p.
  struct Cand {
    double cost = 0, error = 0;
    uint32_t u = 0, v = 0;
    Vec3 p;
  };
  /// A heap entry (small: the placement is computed again when it comes out on top).
  struct Item {
    double cost;
    uint32_t u, v, su, sv;
    bool operator<(const Item& o) const { return cost > o.cost; }  // min-heap
  };

  Vec3 normal(uint32_t t) const {
    const auto& x = T_[t];
    Vec3 n = (P_[x[1]] - P_[x[0]]).cross(P_[x[2]] - P_[x[0]]);
    const double l = n.norm();
    return l > 0 ? Vec3(n / l) : Vec3(0, 0, 0);
  }

  static uint64_t key(uint32_t a, uint32_t b) {
    return a < b ? (uint64_t(a) << 32 | b) : (uint64_t(b) << 32 | a);
  }

  /// Edge use counts: boundary (1) and non-manifold (>2) edges lock or constrain vertices.
  void classify_edges() {
    HugeVector<std::pair<uint64_t, uint32_t>> e;  // key, triangle*3+k
    e.reserve(3 * nt_);
    for (uint32_t t = 0; t < nt_; ++t)
      for (int k = 0; k < 3; ++k) e.emplace_back(key(T_[t][k], T_[t][(k + 1) % 3]), t * 3 + k);
    tbb::parallel_sort(e.begin(), e.end());
    boundary_.assign(nv_, 0);
    for (size_t i = 0; i < e.size();) {
      size_t j = i;
      while (j < e.size() && e[j].first == e[i].first) ++j;
      const uint32_t a = uint32_t(e[i].first >> 32), b = uint32_t(e[i].first);
      edges_.push_back(e[i].first);
      if (j - i == 1) {
        boundary_[a] = boundary_[b] = 1;
        boundary_edges_.push_back(e[i]);
      } else if (j - i > 2) {
        locked_[a] = locked_[b] = 1;
      }
      i = j;
    }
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
    int n = 0;
    for (uint32_t t : vtris_[a])
      if (tri_alive_[t] && has(t, b)) ++n;
    return n == 1;
  }

  bool has(uint32_t t, uint32_t v) const { return T_[t][0] == v || T_[t][1] == v || T_[t][2] == v; }

  void build_quadrics() {
    Q_.assign(nv_, Quadric{});
    for (uint32_t t = 0; t < nt_; ++t) {
      const auto& x = T_[t];
      Vec3 n = (P_[x[1]] - P_[x[0]]).cross(P_[x[2]] - P_[x[0]]);
      const double area2 = n.norm();
      if (area2 <= 0) continue;
      n /= area2;
      const double d = -n.dot(P_[x[0]]);
      for (uint32_t v : x) Q_[v].add_plane(n, d, 0.5 * area2);
    }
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

  double error_of(const Quadric& q, const Vec3& p) const {
    return q.w > 0 ? std::sqrt(std::max(0.0, q.eval(p)) / q.w) : 0.0;
  }

  /// Push the best collapse of edge (a, b), if one is allowed.
  void push_edge(uint32_t a, uint32_t b) {
    Cand best;
    if (!evaluate(a, b, best)) return;
    heap_.push(Item{best.cost, best.u, best.v, stamp_[best.u], stamp_[best.v]});
  }

  /// The best allowed collapse of edge (a, b); false if none is allowed.
  bool evaluate(uint32_t a, uint32_t b, Cand& best) const {
    if (a == b || !vert_alive_[a] || !vert_alive_[b]) return false;
    const bool la = locked_[a], lb = locked_[b];
    if (la && lb) return false;
    const bool ba = boundary_[a], bb = boundary_[b];
    Quadric q = Q_[a];
    q += Q_[b];
    best.cost = std::numeric_limits<double>::infinity();
    auto consider = [&](uint32_t u, uint32_t v, const Vec3& p) {
      const double c = q.eval(p);
      if (c < best.cost) {
        best.cost = c;
        best.u = u;
        best.v = v;
        best.p = p;
      }
    };
    if (ba != bb) {  // boundary - interior: the interior one goes onto the boundary one
      const uint32_t keep = ba ? a : b, go = ba ? b : a;
      if (locked_[go]) return false;
      consider(go, keep, P_[keep]);
    } else if (la || lb) {
      const uint32_t keep = la ? a : b, go = la ? b : a;
      if (ba && !is_boundary_edge(a, b)) return false;
      consider(go, keep, P_[keep]);
    } else {
      if (ba && !is_boundary_edge(a, b)) return false;
      Vec3 opt;
      if (q.optimum(opt)) {
        consider(a, b, opt);
      } else {
        consider(a, b, P_[b]);
        consider(b, a, P_[a]);
        consider(a, b, 0.5 * (P_[a] + P_[b]));
      }
    }
    if (!std::isfinite(best.cost)) return false;
    best.error = error_of(q, best.p);
    return true;
  }

  static double aspect(const Vec3& a, const Vec3& b, const Vec3& c) {
    const double l =
        std::max({(b - a).squaredNorm(), (c - b).squaredNorm(), (a - c).squaredNorm()});
    const double area = 0.5 * (b - a).cross(c - a).norm();
    return area > 0 ? l * std::sqrt(3.0) / (4 * area) : std::numeric_limits<double>::infinity();
  }

  /// Link condition, normal flips, and the optional guards, for u -> v at p.
  bool collapse_ok(uint32_t u, uint32_t v, const Vec3& p) {
    // neighbours of u and v, counted with epoch marks (no sorting)
    if (epoch_ >= 0xfffffff0u) {
      std::fill(mark_.begin(), mark_.end(), 0);
      epoch_ = 0;
    }
    ++epoch_;
    const uint32_t eu = epoch_;
    int shared = 0;
    size_t n_u = 0, n_v = 0;
    for (uint32_t t : vtris_[u]) {
      if (!tri_alive_[t]) continue;
      if (has(t, v)) ++shared;
      for (uint32_t x : T_[t])
        if (x != u && mark_[x] != eu) mark_[x] = eu, ++n_u;
    }
    if (shared == 0) return false;
    const uint32_t ev = ++epoch_;  // second mark: seen from v (and from u, if == eu before)
    int common = 0;
    for (uint32_t t : vtris_[v]) {
      if (!tri_alive_[t]) continue;
      for (uint32_t x : T_[t]) {
        if (x == v || mark_[x] == ev) continue;
        if (mark_[x] == eu) ++common;
        mark_[x] = ev;
        ++n_v;
      }
    }
    if (common != shared) return false;  // would pinch the surface (link condition)
    if (boundary_[u] && boundary_[v] && shared != 1) return false;
    if (L_.max_valence) {
      // valence of v after: neighbours of both, minus u and v, minus merged duplicates
      const size_t val = n_u + n_v - common - 2;
      if (val > L_.max_valence) return false;
    }
    // the triangles that stay, with u or v moved to p
    double worst_before = 0;
    for (int side = 0; side < 2; ++side) {
      const uint32_t w = side == 0 ? u : v;
      for (uint32_t t : vtris_[w]) {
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
        const double ln = n_new.norm();
        if (ln <= 1e-300 || n_old.dot(n_new) <= 1e-6 * n_old.norm() * ln) return false;  // flip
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
          for (uint32_t r : vtris_[u])
            if (tri_alive_[r] && has(r, v)) c.merge(cones_[r]);
          if (c.angle > dev_rad_) return false;
        }
      }
    }
    if (L_.hausdorff > 0 && !hausdorff_ok(u, v, p)) return false;
    return true;
  }

  /// Every sample of the faces around u and v stays within the limit of the new faces.
  bool hausdorff_ok(uint32_t u, uint32_t v, const Vec3& p) {
    new_faces_.clear();
    pts_.clear();
    for (int side = 0; side < 2; ++side) {
      const uint32_t w = side == 0 ? u : v;
      for (uint32_t t : vtris_[w]) {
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
    for (uint32_t t : vtris_[u]) {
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
        vtris_[v].push_back(t);
      }
    }
    std::vector<uint32_t>().swap(vtris_[u]);
    vert_alive_[u] = 0;
    P_[v] = p;
    Q_[v] += Q_[u];
    boundary_[v] = boundary_[v] || boundary_[u];
    ++stamp_[v];
    // drop dead triangles from v's list; update cones and samples of the faces around v
    auto& vt = vtris_[v];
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
    for (uint32_t x : nbr_) push_edge(v, x);
  }

  std::vector<Vec3>& P_;
  std::vector<std::array<uint32_t, 3>>& T_;
  const Limits L_;
  const size_t nv_, nt_;
  HugeVector<uint8_t> locked_, seam_, boundary_, tri_alive_, vert_alive_;
  HugeVector<uint32_t> stamp_, mark_;
  uint32_t epoch_ = 0;
  std::vector<std::vector<uint32_t>> vtris_;
  HugeVector<Quadric> Q_;
  std::vector<std::pair<uint64_t, uint32_t>> boundary_edges_;
  std::vector<Cone> cones_;
  double dev_rad_ = 0;  // the deviation limit in radians
  std::vector<std::vector<Vec3>> samples_;
  BucketQueue<Item> heap_;
  HugeVector<uint64_t> edges_;  // every edge once (key), until the heap is built
  uint64_t faces_ = 0;
  std::vector<uint32_t> nbr_;
  std::vector<std::pair<uint32_t, std::array<Vec3, 3>>> new_faces_;
  std::vector<Vec3> pts_;
};

}  // namespace

Output simplify(std::vector<Vec3>& points, std::vector<std::array<uint32_t, 3>>& triangles,
                const std::vector<uint8_t>& locked, const Limits& limits, bool record_curve,
                const std::function<bool()>& cancelled) {
  Engine e(points, triangles, locked, limits);
  return e.run(record_curve, cancelled);
}

}  // namespace meshpipe::qem
