// Synthetic scan generator (see synth.h for the shape, the counts and the guarantees).
//
// Techniques used (all implemented here from their published descriptions):
//  - Gradient noise with the quintic fade 6t^5 - 15t^4 + 10t^3: K. Perlin, "Improving Noise",
//    SIGGRAPH 2002. Lattice gradients come from a hash instead of a permutation table, and the
//    lattice is taken modulo an integer period so that the noise tiles the torus seamlessly.
//  - Fractional Brownian motion (sum of octaves, lacunarity 2, gain 1/2) and ridged noise
//    (1 - |n|)^2: F. K. Musgrave, in Ebert et al., "Texturing and Modeling: A Procedural
//    Approach", 1994/2003.
//  - Counter-based hashing with the SplitMix64 finalizer: G. L. Steele, D. Lea, C. H. Flood,
//    "Fast Splittable Pseudorandom Number Generators", OOPSLA 2014. Every random quantity is a
//    hash of (seed, purpose, index), never a sequential RNG, so any vertex or face can be
//    generated on its own, in any order.
#include "tools/synth.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "core/error.h"

namespace meshpipe {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr uint64_t kGolden = 0x9e3779b97f4a7c15ull;
constexpr uint64_t kLatticeX = 0xd6e8feb86659fd93ull;
constexpr uint64_t kLatticeY = 0xa0761d6478bd642full;
constexpr uint64_t kMinFaces = 100;
constexpr uint64_t kMaxFaces = uint64_t(1) << 36;
constexpr int kMaxHoles = 1000;
constexpr double kMaxSliverFraction = 0.125;
constexpr int64_t kHoleMargin = 2;  ///< uncarved cells between a hole and the grid border
constexpr int64_t kHoleGap = 2;     ///< uncarved cells between two holes

// Purposes, hashed with the seed so that the random streams are independent.
enum Purpose : uint64_t {
  kHoleCount = 1,
  kHoleShape,
  kHoleRow,
  kDiagonal,
  kSliver,
  kScanNoise,
  kWarp,
  kNoiseLayer,
};

inline uint64_t mix64(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

inline uint64_t key_of(uint64_t seed, uint64_t purpose) {
  return mix64(mix64(seed + kGolden) ^ (purpose * 0x632be59bd9b4e019ull));
}

/// Uniform in [0, 1) from the top 53 bits.
inline double unit(uint64_t h) {
  return double(h >> 11) * (1.0 / 9007199254740992.0);
}

/// Hash-driven sequence for the few per-hole parameters (deterministic, not per vertex).
struct Sequence {
  uint64_t state;
  double next() {
    state += kGolden;
    return unit(mix64(state));
  }
  double range(double lo, double hi) { return lo + (hi - lo) * next(); }
};

// ------------------------------------------------------------------------------------------
// Grid layout and holes
// ------------------------------------------------------------------------------------------

/// A hole: cells [span.first, span.second] (inclusive) of rows row0, row0+1, ...
/// Every span is non-empty and overlaps the spans of the neighbouring rows in at least one
/// column, so the carved set is 4-connected, simply connected and without diagonal-only
/// contacts: removing it leaves a manifold with exactly one new boundary loop.
struct Hole {
  int64_t row0 = 0;
  std::vector<std::pair<int64_t, int64_t>> spans;
  int64_t x0 = 0, x1 = 0, y0 = 0, y1 = 0;  ///< cell bounding box, inclusive
  uint64_t carved = 0;                     ///< cells
  uint64_t inner_vertices = 0;             ///< vertices whose 4 cells are all carved
};

struct Layout {
  bool closed = true;
  uint64_t cols = 0, rows = 0;    ///< cells
  uint64_t vcols = 0, vrows = 0;  ///< vertices
  std::vector<Hole> holes;
  uint64_t carved = 0, inner_vertices = 0;
  uint64_t faces() const { return 2 * (cols * rows - carved); }
  uint64_t vertices() const { return vcols * vrows; }
};

/// Tries to build one hole; false if it leaves the allowed area or comes near another hole.
bool make_hole(const Layout& layout, uint64_t key, double shrink, Hole& hole) {
  Sequence rnd{key};
  const double cols = double(layout.cols), rows = double(layout.rows);
  const double r = std::max(0.5, rows * rnd.range(0.035, 0.085) * shrink);
  const double rx = r * rnd.range(0.75, 1.4);
  const double ry_up = r * rnd.range(0.7, 1.3);
  const double ry_down = r * rnd.range(0.7, 1.3);
  const double shear = rnd.range(-0.35, 0.35);
  const double k1 = rnd.range(1.5, 3.5), p1 = rnd.range(0, 2 * kPi);
  const double k2 = rnd.range(4.0, 7.0), p2 = rnd.range(0, 2 * kPi);
  const double p3 = rnd.range(0, 2 * kPi);
  const double ragged = std::min(1.5, 0.05 * r);
  const double lo = double(kHoleMargin) + 1.2 * r, hi_x = cols - lo, hi_y = rows - lo;
  const double cx = lo < hi_x ? rnd.range(lo, hi_x) : 0.5 * cols;
  const double cy = lo < hi_y ? rnd.range(lo, hi_y) : 0.5 * rows;
  const uint64_t row_key = mix64(key ^ kHoleRow);

  // Span of row j, or an empty one (a > b) outside the disc.
  auto span_of = [&](int64_t j) -> std::pair<int64_t, int64_t> {
    const double dy = double(j) + 0.5 - cy;
    const double q = dy / (dy < 0 ? ry_up : ry_down);
    if (std::abs(q) >= 1.0) return {1, 0};
    const double t = dy / r;
    double w = rx * std::sqrt(1.0 - q * q) *
               (1.0 + 0.22 * std::sin(k1 * t + p1) + 0.12 * std::sin(k2 * t + p2));
    w += ragged * (2.0 * unit(mix64(row_key ^ uint64_t(j))) - 1.0);
    const double c = cx + shear * dy + 0.25 * r * std::sin(1.3 * t + p3);
    return {int64_t(std::ceil(c - w - 0.5)), int64_t(std::floor(c + w - 0.5))};
  };
  auto overlap = [](std::pair<int64_t, int64_t> s, std::pair<int64_t, int64_t> near) {
    s.first = std::min(s.first, near.second);
    s.second = std::max(s.second, near.first);
    return s;
  };

  const int64_t jc = int64_t(std::floor(cy));
  // Every hole contains the 2x2 cell block [m, m+1] x [jc, jc+1], hence at least one
  // unreferenced vertex, however small it is.
  const int64_t m = int64_t(std::floor(cx - 0.5));
  auto with_core = [m](std::pair<int64_t, int64_t> s) -> std::pair<int64_t, int64_t> {
    if (s.first > s.second) return {m, m + 1};
    return {std::min(s.first, m), std::max(s.second, m + 1)};
  };
  const auto center = with_core(span_of(jc));
  std::vector<std::pair<int64_t, int64_t>> up, down;  // rows above / below the center row
  for (int64_t j = jc - 1;; --j) {
    auto s = span_of(j);
    if (s.first > s.second) break;
    up.push_back(overlap(s, up.empty() ? center : up.back()));
  }
  down.push_back(with_core(span_of(jc + 1)));
  for (int64_t j = jc + 2;; ++j) {
    auto s = span_of(j);
    if (s.first > s.second) break;
    down.push_back(overlap(s, down.back()));
  }
  hole.spans.assign(up.rbegin(), up.rend());
  hole.spans.push_back(center);
  hole.spans.insert(hole.spans.end(), down.begin(), down.end());
  hole.row0 = jc - int64_t(up.size());
  hole.y0 = hole.row0;
  hole.y1 = hole.row0 + int64_t(hole.spans.size()) - 1;
  hole.x0 = std::numeric_limits<int64_t>::max();
  hole.x1 = std::numeric_limits<int64_t>::min();
  for (const auto& s : hole.spans) {
    hole.x0 = std::min(hole.x0, s.first);
    hole.x1 = std::max(hole.x1, s.second);
  }
  const int64_t ncols = int64_t(layout.cols), nrows = int64_t(layout.rows);
  if (hole.x0 < kHoleMargin || hole.y0 < kHoleMargin || hole.x1 > ncols - 1 - kHoleMargin ||
      hole.y1 > nrows - 1 - kHoleMargin)
    return false;
  for (const Hole& o : layout.holes) {
    const bool apart = o.x0 - hole.x1 - 1 >= kHoleGap || hole.x0 - o.x1 - 1 >= kHoleGap ||
                       o.y0 - hole.y1 - 1 >= kHoleGap || hole.y0 - o.y1 - 1 >= kHoleGap;
    if (!apart) return false;
  }
  hole.carved = 0;
  hole.inner_vertices = 0;
  for (size_t k = 0; k < hole.spans.size(); ++k) {
    hole.carved += uint64_t(hole.spans[k].second - hole.spans[k].first + 1);
    if (k > 0) {
      const int64_t a = std::max(hole.spans[k - 1].first, hole.spans[k].first);
      const int64_t b = std::min(hole.spans[k - 1].second, hole.spans[k].second);
      if (b > a) hole.inner_vertices += uint64_t(b - a);
    }
  }
  return true;
}

int hole_target(const SynthOptions& o) {
  if (o.holes >= 0) return o.holes;
  return 3 + int(mix64(key_of(o.seed, kHoleCount)) % 4);
}

Layout make_layout(const SynthOptions& o, uint64_t cols, uint64_t rows) {
  Layout layout;
  layout.closed = o.closed;
  layout.cols = cols;
  layout.rows = rows;
  layout.vcols = o.closed ? cols : cols + 1;
  layout.vrows = o.closed ? rows : rows + 1;
  const int want = hole_target(o);
  const uint64_t base = key_of(o.seed, kHoleShape);
  for (int h = 0; h < want; ++h) {
    bool placed = false;
    Hole hole;
    for (int attempt = 0; attempt < 300 && !placed; ++attempt) {
      const uint64_t key = mix64(base ^ (uint64_t(h) << 32) ^ uint64_t(attempt));
      placed = make_hole(layout, key, std::pow(0.985, attempt), hole);
    }
    if (!placed) {
      if (o.holes >= 0)
        throw InvalidArgument("synth: " + std::to_string(o.holes) +
                              " holes do not fit in a mesh of " + std::to_string(o.faces) +
                              " faces");
      break;  // automatic count: keep the holes that fit
    }
    layout.carved += hole.carved;
    layout.inner_vertices += hole.inner_vertices;
    layout.holes.push_back(std::move(hole));
  }
  return layout;
}

void validate(const SynthOptions& o) {
  if (o.faces < kMinFaces || o.faces > kMaxFaces)
    throw InvalidArgument("synth: faces must be in [" + std::to_string(kMinFaces) + ", " +
                          std::to_string(kMaxFaces) + "], got " + std::to_string(o.faces));
  if (o.holes < -1 || o.holes > kMaxHoles)
    throw InvalidArgument("synth: holes must be -1 or in [0, " + std::to_string(kMaxHoles) +
                          "], got " + std::to_string(o.holes));
  if (!(o.sliver_fraction >= 0.0 && o.sliver_fraction <= kMaxSliverFraction))
    throw InvalidArgument("synth: sliver_fraction must be in [0, 0.125]");
  if (!(o.noise >= 0.0 && std::isfinite(o.noise)))
    throw InvalidArgument("synth: noise must be finite and >= 0");
  if (o.batch_size == 0) throw InvalidArgument("synth: batch_size must be >= 1");
}

/// Picks cols x rows so that the face count after carving is as close to the target as the
/// neighbourhood of the ideal grid allows.
Layout choose_layout(const SynthOptions& o) {
  validate(o);
  const double aspect = o.closed ? 2.2 : 1.5;  // cols / rows, for roughly square cells
  const double target = double(o.faces);
  auto grid_for = [&](double carved_fraction) {
    const double cells = target / (2.0 * (1.0 - carved_fraction));
    const uint64_t rows = std::max<uint64_t>(5, uint64_t(std::llround(std::sqrt(cells / aspect))));
    const uint64_t cols = std::max<uint64_t>(5, uint64_t(std::llround(cells / double(rows))));
    return std::make_pair(cols, rows);
  };
  double fraction = 0.0;
  std::pair<uint64_t, uint64_t> grid = grid_for(fraction);
  for (int it = 0; it < 3; ++it) {
    const Layout l = make_layout(o, grid.first, grid.second);
    fraction = double(l.carved) / double(l.cols * l.rows);
    grid = grid_for(fraction);
  }
  Layout best;
  double best_err = std::numeric_limits<double>::infinity();
  // Small grids have coarse steps (and holes that change shape with the grid): look wider.
  const uint64_t cells = grid.first * grid.second;
  const int64_t reach_r = cells < 20000 ? 5 : cells < 1000000 ? 3 : 1;
  const int64_t reach_c = cells < 20000 ? 10 : cells < 1000000 ? 6 : 3;
  for (int64_t dr = -reach_r; dr <= reach_r; ++dr) {
    for (int64_t dc = -reach_c; dc <= reach_c; ++dc) {
      const int64_t rows = int64_t(grid.second) + dr, cols = int64_t(grid.first) + dc;
      if (rows < 5 || cols < 5) continue;
      Layout l = make_layout(o, uint64_t(cols), uint64_t(rows));
      const double err = std::abs(double(l.faces()) - target);
      if (err < best_err) {
        best_err = err;
        best = std::move(l);
      }
    }
  }
  return best;
}

SynthStats stats_of(const Layout& l) {
  SynthStats s;
  s.vertices = l.vertices();
  s.faces = l.faces();
  s.referenced_vertices = l.vertices() - l.inner_vertices;
  s.holes = l.holes.size();
  s.boundary_loops_expected = l.holes.size() + (l.closed ? 0 : 1);
  s.cols = l.cols;
  s.rows = l.rows;
  return s;
}

// ------------------------------------------------------------------------------------------
// Geometry
// ------------------------------------------------------------------------------------------

/// One noise layer: an octave of periodic gradient noise and how it enters the displacement.
struct Layer {
  enum Kind { kFbm, kRidge, kCrease } kind;
  uint64_t pu, pv;  ///< lattice periods (cells of the noise lattice over the parameter domain)
  double amp;
  uint64_t key;
};

/// The part of a lattice evaluation that depends on one coordinate only, precomputed per grid
/// column and per grid row (the parameter warp is separable).
struct AxisTerm {
  uint32_t h0, h1;  ///< hashes of the two surrounding lattice lines, in [0, kTableSize)
  double d, f;      ///< fractional position within the lattice cell and its fade
};

constexpr uint32_t kTableSize = 4096;

/// Gradients of the lattice: a seeded table of 4096 directions (out of 16 unit vectors),
/// looked up at (hash(column) + hash(row)) mod 4096 as in Perlin's permutation scheme.
struct Gradients {
  double x[16], y[16];
  uint8_t table[kTableSize];
  explicit Gradients(uint64_t key) {
    for (int k = 0; k < 16; ++k) {
      x[k] = std::cos((k + 0.5) * 2 * kPi / 16);
      y[k] = std::sin((k + 0.5) * 2 * kPi / 16);
    }
    for (uint32_t k = 0; k < kTableSize; ++k) table[k] = uint8_t(mix64(key ^ k) >> 60);
  }
};

inline double fade(double t) {
  return t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
}

AxisTerm axis_term(double s, uint64_t period, uint64_t mult, uint64_t key) {
  const double x = s * double(period);
  const double fl = std::floor(x);
  int64_t c0 = int64_t(fl) % int64_t(period);
  if (c0 < 0) c0 += int64_t(period);
  const int64_t c1 = c0 + 1 == int64_t(period) ? 0 : c0 + 1;
  const double d = x - fl;
  return {uint32_t(mix64(uint64_t(c0) * mult + key) % kTableSize),
          uint32_t(mix64(uint64_t(c1) * mult + key) % kTableSize), d, fade(d)};
}

/// Periodic gradient noise from the precomputed column and row terms, about [-1, 1].
inline double lattice_noise(const AxisTerm& X, const AxisTerm& Y, const Gradients& g) {
  constexpr uint32_t mask = kTableSize - 1;
  const unsigned h00 = g.table[(X.h0 + Y.h0) & mask], h10 = g.table[(X.h1 + Y.h0) & mask];
  const unsigned h01 = g.table[(X.h0 + Y.h1) & mask], h11 = g.table[(X.h1 + Y.h1) & mask];
  const double dx = X.d, dy = Y.d;
  const double n00 = g.x[h00] * dx + g.y[h00] * dy;
  const double n10 = g.x[h10] * (dx - 1.0) + g.y[h10] * dy;
  const double n01 = g.x[h01] * dx + g.y[h01] * (dy - 1.0);
  const double n11 = g.x[h11] * (dx - 1.0) + g.y[h11] * (dy - 1.0);
  const double a = n00 + X.f * (n10 - n00);
  const double b = n01 + X.f * (n11 - n01);
  return 1.4 * (a + Y.f * (b - a));
}

/// Monotone warp of [0,1] (open) or of the circle (closed): uneven triangle sizes.
struct Warp {
  double a1, a2, p1, p2;
  int k2;
  bool periodic;
  double operator()(double x) const {
    if (periodic)
      return x + a1 * std::sin(2 * kPi * x + p1) / (2 * kPi) +
             a2 * std::sin(2 * kPi * k2 * x + p2) / (2 * kPi * k2);
    // sin(2 pi k x) vanishes at both ends: the patch keeps its extent.
    return x + a1 * std::sin(2 * kPi * x) / (2 * kPi) +
           a2 * std::sin(2 * kPi * k2 * x) / (2 * kPi * k2);
  }
};

Warp make_warp(uint64_t key, bool periodic) {
  Sequence rnd{key};
  Warp w;
  w.periodic = periodic;
  // |a1| + |a2| <= 0.65: the derivative stays >= 0.35, cell sizes vary up to about 4.7x.
  w.a1 = rnd.range(0.2, 0.4) * (rnd.next() < 0.5 ? -1 : 1);
  w.a2 = rnd.range(0.1, 0.25) * (rnd.next() < 0.5 ? -1 : 1);
  w.p1 = rnd.range(0, 2 * kPi);
  w.p2 = rnd.range(0, 2 * kPi);
  w.k2 = 2 + int(rnd.next() * 3);
  return w;
}

inline double to_float(double x) {
  return double(float(x));
}

/// Evaluates vertex positions of a layout. Everything is a function of (seed, i, j).
class Shape {
 public:
  Shape(const SynthOptions& o, const Layout& l)
      : gradients_(key_of(o.seed, kNoiseLayer)),
        closed_(l.closed),
        cols_(l.cols),
        rows_(l.rows),
        vcols_(l.vcols),
        vrows_(l.vrows) {
    const uint64_t seed = o.seed;
    // Noise layers. Base lattice periods roughly follow the aspect of the parameter domain.
    uint64_t bu, bv;
    if (closed_) {
      bu = 5;
      bv = 2;
    } else {
      bv = 3;
      bu = std::max<uint64_t>(1, uint64_t(std::llround(3.0 * double(cols_) / double(rows_))));
    }
    const double amp = closed_ ? 0.11 : 0.16;
    // Octaves down to a few grid cells per noise cell, at most 7.
    const double cells_per_lattice = double(cols_) / double(bu);
    const int octaves =
        std::clamp(int(std::ceil(std::log2(std::max(1.0, cells_per_lattice / 6.0)))), 1, 7);
    uint64_t layer_id = 0;
    auto add = [&](Layer::Kind kind, uint64_t pu, uint64_t pv, double a) {
      layers_.push_back({kind, pu, pv, a, key_of(seed, kNoiseLayer + 16 * (++layer_id))});
    };
    for (int k = 0; k < octaves; ++k) add(Layer::kFbm, bu << k, bv << k, amp * std::ldexp(1.0, -k));
    add(Layer::kRidge, bu * 2, bv * 2, closed_ ? 0.045 : 0.09);
    // Finer ridges only where the grid resolves them (small meshes would turn them to spikes).
    if (double(cols_) >= 32.0 * double(bu))
      add(Layer::kRidge, bu * 4, bv * 4, closed_ ? 0.02 : 0.035);
    add(Layer::kCrease, bu * 3, bv * 3, closed_ ? 0.05 : 0.04);
    nl_ = layers_.size();

    const Warp wu = make_warp(key_of(seed, kWarp), closed_);
    const Warp wv = make_warp(key_of(seed, kWarp + 1000), closed_);
    su_.resize(vcols_);
    tv_.resize(vrows_);
    for (uint64_t i = 0; i < vcols_; ++i) su_[i] = wu(double(i) / double(cols_));
    for (uint64_t j = 0; j < vrows_; ++j) tv_[j] = wv(double(j) / double(rows_));
    col_terms_.resize(vcols_ * nl_);
    for (uint64_t i = 0; i < vcols_; ++i)
      for (size_t k = 0; k < nl_; ++k)
        col_terms_[i * nl_ + k] = axis_term(su_[i], layers_[k].pu, kLatticeX, layers_[k].key);
    if (closed_) {
      // The ring itself bends up and down and breathes in and out along its length, so that
      // the rock is not a symmetric doughnut.
      Sequence rnd{key_of(seed, kWarp + 2000)};
      const double bend = rnd.range(0.08, 0.16), bend_phase = rnd.range(0, 2 * kPi);
      const double breathe = rnd.range(0.05, 0.12), breathe_phase = rnd.range(0, 2 * kPi);
      cos_u_.resize(vcols_);
      sin_u_.resize(vcols_);
      ring_r_.resize(vcols_);
      ring_z_.resize(vcols_);
      for (uint64_t i = 0; i < vcols_; ++i) {
        const double theta = 2 * kPi * su_[i];
        cos_u_[i] = std::cos(theta);
        sin_u_[i] = std::sin(theta);
        ring_r_[i] = kMajor * (1.0 + breathe * std::cos(3 * theta + breathe_phase));
        ring_z_[i] = bend * std::sin(2 * theta + bend_phase);
      }
      spacing_ = 2 * kPi * kMajor / double(cols_);
    } else {
      width_ = 2.0;
      height_ = 2.0 * double(rows_) / double(cols_);
      spacing_ = width_ / double(cols_);
    }
    noise_amp_ = o.noise * 0.1 * spacing_;
    noise_key_ = key_of(seed, kScanNoise);
    diag_key_ = key_of(seed, kDiagonal);
    sliver_key_ = key_of(seed, kSliver);
    sliver_prob_ = std::min(1.0, 8.0 * o.sliver_fraction);  // one sliver per chosen vertex
  }

  /// Per-row noise terms and trigonometry.
  struct Row {
    uint64_t j = ~uint64_t(0);
    std::vector<AxisTerm> terms;
    double c = 0, s = 0, t = 0;
  };
  void setup_row(uint64_t j, Row& row) const {
    if (row.j == j) return;
    row.j = j;
    row.terms.resize(nl_);
    row.t = tv_[j];
    for (size_t k = 0; k < nl_; ++k)
      row.terms[k] = axis_term(row.t, layers_[k].pv, kLatticeY, layers_[k].key ^ kLatticeX);
    if (closed_) {
      row.c = std::cos(2 * kPi * row.t);
      row.s = std::sin(2 * kPi * row.t);
    }
  }

  /// Whether cell (i, j) is split along v00-v11 (else along v10-v01).
  bool main_diagonal(uint64_t i, uint64_t j) const {
    return (mix64(diag_key_ ^ (j * cols_ + i)) >> 63) != 0;
  }

  uint64_t index(uint64_t i, uint64_t j) const { return j * vcols_ + i; }

  /// Position before sliver moves, rounded to float.
  void base_position(uint64_t i, const Row& row, double* p) const {
    const Gradients& g = gradients_;
    const AxisTerm* X = &col_terms_[i * nl_];
    double d = 0.0;
    for (size_t k = 0; k < nl_; ++k) {
      const double n = lattice_noise(X[k], row.terms[k], g);
      switch (layers_[k].kind) {
        case Layer::kFbm:
          d += layers_[k].amp * n;
          break;
        case Layer::kRidge: {
          const double r = 1.0 - std::min(1.0, std::abs(n));
          d += layers_[k].amp * (r * r - 0.35);
          break;
        }
        case Layer::kCrease:
          d -= layers_[k].amp * std::abs(n);
          break;
      }
    }
    // Scanner noise along the normal: triangular distribution in [-amp, amp].
    const uint64_t h = mix64(noise_key_ ^ index(i, row.j));
    d += noise_amp_ * (double(h >> 40) + double(h & 0xffffff) - double(0xffffff)) *
         (1.0 / double(0x1000000));
    if (closed_) {
      // Tube point: ring centre + rr * (cos(phi) * radial + sin(phi) * z), then squashed.
      const double rr = kMinor + d;
      const double ring = ring_r_[i] + rr * row.c;
      p[0] = to_float(ring * cos_u_[i]);
      p[1] = to_float(0.85 * ring * sin_u_[i]);
      p[2] = to_float(0.75 * (ring_z_[i] + rr * row.s));
    } else {
      p[0] = to_float(width_ * su_[i]);
      p[1] = to_float(height_ * row.t);
      p[2] = to_float(d);
    }
  }

  /// Sliver vertices: only (even, even) grid vertices away from the wrap and the border, so no
  /// triangle holds two moved vertices and the neighbours used below are never moved.
  bool is_sliver(uint64_t i, uint64_t j) const {
    if (sliver_prob_ <= 0.0 || (i & 1) || (j & 1)) return false;
    if (closed_) {
      if (i + 1 >= cols_ || j + 1 >= rows_) return false;
    } else if (i == 0 || j == 0 || i + 1 >= vcols_ - 1 || j + 1 >= vrows_ - 1) {
      return false;
    }
    return unit(mix64(sliver_key_ ^ index(i, j))) < sliver_prob_;
  }

  /// Moves base position p of vertex (i, j) almost onto the edge opposite to it in one of its
  /// triangles of cell (i, j): the triangle becomes a needle/cap with a tiny min angle.
  void make_sliver(uint64_t i, const Row& row, Row& next_row, double* p) const {
    const uint64_t j = row.j;
    setup_row(j + 1, next_row);
    const uint64_t h = mix64(sliver_key_ ^ ~index(i, j));
    const uint64_t i1 = i + 1;  // no wrap: is_sliver() excludes the last column and row
    double a[3], b[3];
    if (main_diagonal(i, j)) {
      // triangles (v00, v10, v11) and (v00, v11, v01): opposite edges v10-v11 or v11-v01
      base_position(i1, next_row, a);  // v11
      if (h & 1) {
        base_position(i1, row, b);  // v10
      } else {
        base_position(i, next_row, b);  // v01
      }
    } else {
      // triangle (v00, v10, v01): opposite edge v10-v01
      base_position(i1, row, a);
      base_position(i, next_row, b);
    }
    const double t = 0.3 + 0.4 * unit(mix64(h));
    double eps = 0.0005 + 0.0025 * unit(mix64(h ^ 0x5bd1e995));
    double m[3], off2 = 0.0, mag = 0.0;
    for (int k = 0; k < 3; ++k) {
      m[k] = a[k] + t * (b[k] - a[k]);
      off2 += (p[k] - m[k]) * (p[k] - m[k]);
      mag = std::max(mag, std::abs(m[k]));
    }
    // Keep the offset at >= 64 float ulps so that rounding cannot flatten or flip the sliver.
    const double off = std::sqrt(off2), min_off = std::ldexp(std::max(mag, 1e-30), -17);
    if (off > 0 && eps * off < min_off) eps = std::min(1.0, min_off / off);
    for (int k = 0; k < 3; ++k) p[k] = to_float(m[k] + eps * (p[k] - m[k]));
  }

  uint64_t cols() const { return cols_; }
  uint64_t rows() const { return rows_; }
  uint64_t vcols() const { return vcols_; }
  uint64_t vrows() const { return vrows_; }

 private:
  static constexpr double kMajor = 1.0, kMinor = 0.42;
  Gradients gradients_;
  bool closed_;
  uint64_t cols_, rows_, vcols_, vrows_;
  std::vector<Layer> layers_;
  size_t nl_ = 0;
  std::vector<double> su_, tv_, cos_u_, sin_u_, ring_r_, ring_z_;
  std::vector<AxisTerm> col_terms_;
  double width_ = 0, height_ = 0, spacing_ = 0, noise_amp_ = 0, sliver_prob_ = 0;
  uint64_t noise_key_ = 0, diag_key_ = 0, sliver_key_ = 0;
};

}  // namespace

SynthStats synth_counts(const SynthOptions& options) {
  return stats_of(choose_layout(options));
}

SynthStats synthesize_scan(MeshSink& sink, const SynthOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  const Layout layout = choose_layout(options);
  SynthStats stats = stats_of(layout);
  const Shape shape(options, layout);

  StreamHeader header;
  header.source = "synth";
  header.vertex_count = stats.vertices;
  header.face_count = stats.faces;
  header.precision = Precision::Float32;
  header.metadata.comments.push_back(
      "generated by meshpipe synth seed=" + std::to_string(options.seed) +
      " faces=" + std::to_string(options.faces));
  header.metadata.face_count_type = ScalarType::UInt8;
  header.metadata.face_index_type = stats.vertices > uint64_t(std::numeric_limits<int32_t>::max())
                                        ? ScalarType::UInt32
                                        : ScalarType::Int32;
  sink.begin(header);

  // Progress in work units: a vertex costs about as much as 8 faces.
  const double total_work = 8.0 * double(stats.vertices) + double(stats.faces);
  auto report = [&](uint64_t vertices_done, uint64_t faces_done) {
    if (!options.progress) return;
    const double f =
        total_work > 0 ? (8.0 * double(vertices_done) + double(faces_done)) / total_work : 1.0;
    if (!options.progress(std::min(1.0, f))) throw Cancelled();
  };

  const size_t bs = options.batch_size;
  // ---- vertices, row by row ----
  {
    std::vector<double> pos(3 * std::min<uint64_t>(bs, stats.vertices));
    Shape::Row row, next_row;
    uint64_t done = 0;
    size_t n = 0;
    auto flush = [&] {
      VertexBatch batch;
      batch.first = done;
      batch.count = n;
      batch.positions = pos.data();
      sink.vertices(batch);
      done += n;
      n = 0;
      report(done, 0);
    };
    BBox& box = stats.bbox;
    double lo[3] = {box.min[0], box.min[1], box.min[2]},
           hi[3] = {box.max[0], box.max[1], box.max[2]};
    for (uint64_t j = 0; j < shape.vrows(); ++j) {
      shape.setup_row(j, row);
      for (uint64_t i = 0; i < shape.vcols(); ++i) {
        double* p = &pos[3 * n];
        shape.base_position(i, row, p);
        if (shape.is_sliver(i, j)) shape.make_sliver(i, row, next_row, p);
        for (int k = 0; k < 3; ++k) {
          lo[k] = std::min(lo[k], p[k]);
          hi[k] = std::max(hi[k], p[k]);
        }
        if (++n == bs) flush();
      }
    }
    if (n > 0) flush();
    box.min = Vec3(lo[0], lo[1], lo[2]);
    box.max = Vec3(hi[0], hi[1], hi[2]);
  }

  // ---- faces, row by row ----
  {
    const size_t cap = std::min<uint64_t>(bs, stats.faces);
    std::vector<uint64_t> offsets(cap + 1), idx(3 * cap);
    for (size_t k = 0; k <= cap; ++k) offsets[k] = 3 * k;
    uint64_t done = 0;
    size_t n = 0;
    auto flush = [&] {
      FaceBatch batch;
      batch.first = done;
      batch.count = n;
      batch.offsets = offsets.data();
      batch.indices = idx.data();
      sink.faces(batch);
      done += n;
      n = 0;
      report(stats.vertices, done);
    };
    auto emit = [&](uint64_t a, uint64_t b, uint64_t c) {
      uint64_t* t = &idx[3 * n];
      t[0] = a;
      t[1] = b;
      t[2] = c;
      if (++n == bs) flush();
    };
    const uint64_t cols = shape.cols(), rows = shape.rows(), vcols = shape.vcols();
    std::vector<std::pair<int64_t, int64_t>> carved;  // spans of the current row
    for (uint64_t j = 0; j < rows; ++j) {
      carved.clear();
      for (const Hole& h : layout.holes)
        if (int64_t(j) >= h.y0 && int64_t(j) <= h.y1) carved.push_back(h.spans[j - h.y0]);
      std::sort(carved.begin(), carved.end());
      size_t next_span = 0;
      const uint64_t r0 = j * vcols, r1 = (j + 1 == shape.vrows() ? 0 : j + 1) * vcols;
      for (uint64_t i = 0; i < cols; ++i) {
        if (next_span < carved.size() && int64_t(i) >= carved[next_span].first) {
          i = uint64_t(carved[next_span].second);  // skip the carved span
          ++next_span;
          continue;
        }
        const uint64_t i1 = i + 1 == vcols ? 0 : i + 1;
        const uint64_t v00 = r0 + i, v10 = r0 + i1, v01 = r1 + i, v11 = r1 + i1;
        if (shape.main_diagonal(i, j)) {
          emit(v00, v10, v11);
          emit(v00, v11, v01);
        } else {
          emit(v00, v10, v01);
          emit(v10, v11, v01);
        }
      }
    }
    if (n > 0) flush();
    if (done != stats.faces) throw Error("synth: internal error, face count mismatch");
  }

  ReadStats read_stats;
  read_stats.vertices = stats.vertices;
  read_stats.faces = stats.faces;
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  sink.end(read_stats);
  return stats;
}

HalfedgeMesh shuffled_vertices(const HalfedgeMesh& mesh, uint32_t seed) {
  std::vector<uint32_t> order(mesh.vertices_size());
  for (uint32_t i = 0; i < order.size(); ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), std::mt19937(seed));
  std::vector<uint32_t> new_of_old(order.size());
  HalfedgeMesh r;
  r.reserve(order.size(), mesh.n_edges(), mesh.n_faces());
  for (uint32_t i = 0; i < order.size(); ++i) {
    new_of_old[order[i]] = i;
    r.add_vertex(mesh.position(Vertex(order[i])));
  }
  std::vector<uint64_t> off{0}, ind;
  for (Face f : mesh.faces()) {
    for (Vertex v : mesh.vertices(f)) ind.push_back(new_of_old[v.idx()]);
    off.push_back(ind.size());
  }
  r.build_from_polygons(off.data(), ind.data(), off.size() - 1);
  return r;
}

}  // namespace meshpipe
