// Tests of the synthetic scan generator (tools/synth.h).
#include "tools/synth.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <numeric>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/error.h"
#include "core/mesh_builder.h"

namespace meshpipe {
namespace {

/// Collects the whole stream and checks the call order and batch layout on the way.
class CollectSink : public MeshSink {
 public:
  explicit CollectSink(size_t max_batch = 0) : max_batch_(max_batch) {}
  void begin(const StreamHeader& h) override {
    EXPECT_EQ(state, 0);
    state = 1;
    header = h;
  }
  void vertices(const VertexBatch& b) override {
    EXPECT_EQ(state, 1);
    EXPECT_EQ(b.first, positions.size() / 3);
    EXPECT_GT(b.count, 0u);
    if (max_batch_) {
      EXPECT_LE(b.count, max_batch_);
    }
    EXPECT_TRUE(b.attributes.empty());
    positions.insert(positions.end(), b.positions, b.positions + 3 * b.count);
    ++vertex_batches;
  }
  void faces(const FaceBatch& b) override {
    EXPECT_TRUE(state == 1 || state == 2);
    state = 2;
    EXPECT_EQ(b.first, indices.size() / 3);
    EXPECT_GT(b.count, 0u);
    if (max_batch_) {
      EXPECT_LE(b.count, max_batch_);
    }
    for (size_t k = 0; k <= b.count; ++k) ASSERT_EQ(b.offsets[k], 3 * k);
    indices.insert(indices.end(), b.indices, b.indices + 3 * b.count);
    ++face_batches;
  }
  void end(const ReadStats& s) override {
    EXPECT_TRUE(state == 1 || state == 2);
    state = 3;
    stats = s;
  }
  uint64_t vertex_count() const { return positions.size() / 3; }
  uint64_t face_count() const { return indices.size() / 3; }

  int state = 0;
  StreamHeader header;
  ReadStats stats;
  std::vector<double> positions;
  std::vector<uint64_t> indices;
  size_t vertex_batches = 0, face_batches = 0;

 private:
  size_t max_batch_;
};

/// Discards everything; samples the resident set size after each batch.
class DiscardSink : public MeshSink {
 public:
  void begin(const StreamHeader&) override { sample(); }
  void vertices(const VertexBatch& b) override {
    vertices_seen += b.count;
    sample();
  }
  void faces(const FaceBatch& b) override {
    faces_seen += b.count;
    sample();
  }
  void end(const ReadStats&) override { sample(); }
  static long rss_kb() {
    std::ifstream in("/proc/self/status");
    std::string line;
    while (std::getline(in, line))
      if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
    return -1;
  }
  void sample() { peak_kb = std::max(peak_kb, rss_kb()); }
  long peak_kb = 0;
  uint64_t vertices_seen = 0, faces_seen = 0;
};

struct UnionFind {
  std::vector<uint64_t> parent;
  explicit UnionFind(size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  uint64_t find(uint64_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(uint64_t a, uint64_t b) { parent[find(a)] = find(b); }
};

/// Exact combinatorial check of a triangle soup.
struct Topology {
  bool ok = true;
  std::string problem;
  uint64_t edges = 0, boundary_edges = 0, boundary_loops = 0, components = 0;
  uint64_t referenced = 0, unreferenced = 0;
  int64_t euler = 0;  ///< referenced vertices - edges + faces
};

Topology check_topology(uint64_t nv, const std::vector<uint64_t>& idx) {
  Topology t;
  auto fail = [&](const std::string& why) {
    if (t.ok) t.problem = why;
    t.ok = false;
  };
  const uint64_t nf = idx.size() / 3;
  // directed edge (a -> b) -> corner of a in the face that holds it (3*f + k)
  std::unordered_map<uint64_t, uint64_t> directed;
  directed.reserve(3 * nf);
  auto key = [nv](uint64_t a, uint64_t b) { return a * nv + b; };
  std::vector<char> used(nv, 0);
  for (uint64_t f = 0; f < nf; ++f) {
    const uint64_t* v = &idx[3 * f];
    for (int k = 0; k < 3; ++k) {
      if (v[k] >= nv) {
        fail("index out of range");
        return t;
      }
      used[v[k]] = 1;
    }
    if (v[0] == v[1] || v[1] == v[2] || v[0] == v[2]) fail("degenerate face");
    for (int k = 0; k < 3; ++k)
      if (!directed.emplace(key(v[k], v[(k + 1) % 3]), 3 * f + k).second)
        fail("directed edge used twice (inconsistent orientation or non-manifold edge)");
  }
  // Corners around each vertex, joined across interior edges: one fan per vertex.
  UnionFind corners(3 * nf), faces(nf);
  std::unordered_map<uint64_t, uint64_t> boundary_next;  // boundary halfedge a -> b
  for (const auto& [k, corner] : directed) {
    const uint64_t a = k / nv, b = k % nv;
    auto it = directed.find(key(b, a));
    if (it == directed.end()) {
      ++t.boundary_edges;
      ++t.edges;
      if (!boundary_next.emplace(a, b).second) fail("vertex with two outgoing boundary edges");
      continue;
    }
    if (a < b) ++t.edges;
    const uint64_t f = corner / 3, g = it->second / 3;
    faces.unite(f, g);
    // corner of a in f is `corner`; corner of a in g is the one after it->second in g.
    corners.unite(corner, 3 * g + (it->second % 3 + 1) % 3);
  }
  std::vector<uint64_t> fan_of(nv, ~uint64_t(0));
  for (uint64_t c = 0; c < 3 * nf; ++c) {
    const uint64_t v = idx[c], r = corners.find(c);
    if (fan_of[v] == ~uint64_t(0)) {
      fan_of[v] = r;
    } else if (fan_of[v] != r) {
      fail("non-manifold vertex " + std::to_string(v));
    }
  }
  // Boundary loops.
  std::unordered_map<uint64_t, char> visited;
  for (const auto& [start, next] : boundary_next) {
    (void)next;
    if (visited.count(start)) continue;
    uint64_t v = start;
    uint64_t steps = 0;
    while (!visited.count(v)) {
      visited[v] = 1;
      auto it = boundary_next.find(v);
      if (it == boundary_next.end()) {
        fail("open boundary chain");
        break;
      }
      v = it->second;
      if (++steps > boundary_next.size()) break;
    }
    ++t.boundary_loops;
  }
  for (uint64_t f = 0; f < nf; ++f)
    if (faces.find(f) == f) ++t.components;
  for (uint64_t v = 0; v < nv; ++v) (used[v] ? t.referenced : t.unreferenced)++;
  t.euler = int64_t(t.referenced) - int64_t(t.edges) + int64_t(nf);
  return t;
}

double min_angle_deg(const double* a, const double* b, const double* c) {
  auto angle = [](const double* p, const double* q, const double* r) {
    double u[3], w[3];
    for (int k = 0; k < 3; ++k) {
      u[k] = q[k] - p[k];
      w[k] = r[k] - p[k];
    }
    const double dot = u[0] * w[0] + u[1] * w[1] + u[2] * w[2];
    const double cx = u[1] * w[2] - u[2] * w[1], cy = u[2] * w[0] - u[0] * w[2],
                 cz = u[0] * w[1] - u[1] * w[0];
    return std::atan2(std::sqrt(cx * cx + cy * cy + cz * cz), dot) * 180.0 / M_PI;
  };
  return std::min({angle(a, b, c), angle(b, c, a), angle(c, a, b)});
}

uint64_t count_slivers(const CollectSink& s, double below_deg) {
  uint64_t n = 0;
  for (uint64_t f = 0; f < s.face_count(); ++f) {
    const uint64_t* v = &s.indices[3 * f];
    if (min_angle_deg(&s.positions[3 * v[0]], &s.positions[3 * v[1]], &s.positions[3 * v[2]]) <
        below_deg)
      ++n;
  }
  return n;
}

SynthOptions opts(uint64_t faces, bool closed, uint64_t seed = 1) {
  SynthOptions o;
  o.faces = faces;
  o.closed = closed;
  o.seed = seed;
  return o;
}

class SynthModes : public ::testing::TestWithParam<bool> {};

TEST_P(SynthModes, StreamMatchesCounts) {
  for (uint64_t faces : {1000u, 10000u, 100000u}) {
    for (uint64_t seed : {1u, 7u}) {
      SCOPED_TRACE("faces=" + std::to_string(faces) + " seed=" + std::to_string(seed));
      SynthOptions o = opts(faces, GetParam(), seed);
      o.batch_size = 4096;
      const SynthStats expected = synth_counts(o);
      CollectSink sink(o.batch_size);
      const SynthStats got = synthesize_scan(sink, o);
      EXPECT_EQ(sink.state, 3);
      EXPECT_EQ(got.vertices, expected.vertices);
      EXPECT_EQ(got.faces, expected.faces);
      EXPECT_EQ(got.referenced_vertices, expected.referenced_vertices);
      EXPECT_EQ(got.holes, expected.holes);
      EXPECT_EQ(got.boundary_loops_expected, expected.boundary_loops_expected);
      EXPECT_EQ(sink.vertex_count(), got.vertices);
      EXPECT_EQ(sink.face_count(), got.faces);
      ASSERT_TRUE(sink.header.vertex_count && sink.header.face_count);
      EXPECT_EQ(*sink.header.vertex_count, got.vertices);
      EXPECT_EQ(*sink.header.face_count, got.faces);
      EXPECT_EQ(sink.stats.vertices, got.vertices);
      EXPECT_EQ(sink.stats.faces, got.faces);
      EXPECT_GE(got.holes, 3u);
      EXPECT_LE(got.holes, 6u);
      EXPECT_GE(got.seconds, 0.0);
    }
  }
}

TEST_P(SynthModes, FaceCountWithinOnePercent) {
  for (uint64_t faces : {1000u, 10000u, 100000u, 1000000u, 100000000u}) {
    for (uint64_t seed = 1; seed <= 5; ++seed) {
      const SynthStats s = synth_counts(opts(faces, GetParam(), seed));
      EXPECT_LE(std::abs(double(s.faces) - double(faces)), 0.01 * double(faces))
          << "faces=" << faces << " seed=" << seed << " got " << s.faces;
    }
  }
  // A sweep of targets: the guarantee holds for every target >= 1000.
  for (double f = 1000; f < 3e5; f *= 1.09) {
    for (uint64_t seed : {2u, 3u}) {
      const uint64_t faces = uint64_t(f);
      const SynthStats s = synth_counts(opts(faces, GetParam(), seed));
      EXPECT_LE(std::abs(double(s.faces) - double(faces)), 0.01 * double(faces))
          << "faces=" << faces << " seed=" << seed << " got " << s.faces;
    }
  }
}

TEST_P(SynthModes, Deterministic) {
  SynthOptions o = opts(20000, GetParam(), 42);
  CollectSink a, b, c;
  synthesize_scan(a, o);
  o.batch_size = 777;  // batching must not change the stream
  synthesize_scan(b, o);
  ASSERT_EQ(a.positions.size(), b.positions.size());
  EXPECT_EQ(
      0, std::memcmp(a.positions.data(), b.positions.data(), a.positions.size() * sizeof(double)));
  EXPECT_EQ(a.indices, b.indices);
  o.seed = 43;
  synthesize_scan(c, o);
  const size_t n = std::min(a.positions.size(), c.positions.size());
  EXPECT_TRUE(a.positions.size() != c.positions.size() ||
              std::memcmp(a.positions.data(), c.positions.data(), n * sizeof(double)) != 0);
  EXPECT_NE(a.indices, c.indices);
}

TEST_P(SynthModes, ValidManifold) {
  const bool closed = GetParam();
  for (uint64_t faces : {1000u, 30000u, 200000u}) {
    for (uint64_t seed : {1u, 2u, 3u, 11u}) {
      SCOPED_TRACE("faces=" + std::to_string(faces) + " seed=" + std::to_string(seed));
      CollectSink sink;
      const SynthStats s = synthesize_scan(sink, opts(faces, closed, seed));
      const Topology t = check_topology(s.vertices, sink.indices);
      EXPECT_TRUE(t.ok) << t.problem;
      EXPECT_EQ(t.boundary_loops, s.boundary_loops_expected);
      EXPECT_EQ(s.boundary_loops_expected, s.holes + (closed ? 0 : 1));
      EXPECT_EQ(t.components, 1u);
      EXPECT_EQ(t.referenced, s.referenced_vertices);
      EXPECT_GT(t.unreferenced, 0u);  // holes > 0 by default
      // torus minus H discs: chi = -H; disc minus H discs: chi = 1 - H
      EXPECT_EQ(t.euler, (closed ? 0 : 1) - int64_t(s.holes));
    }
  }
}

TEST_P(SynthModes, HoleCountOption) {
  const bool closed = GetParam();
  {
    SynthOptions o = opts(20000, closed);
    o.holes = 0;
    CollectSink sink;
    const SynthStats s = synthesize_scan(sink, o);
    EXPECT_EQ(s.holes, 0u);
    EXPECT_EQ(s.referenced_vertices, s.vertices);
    const Topology t = check_topology(s.vertices, sink.indices);
    EXPECT_TRUE(t.ok) << t.problem;
    EXPECT_EQ(t.boundary_loops, closed ? 0u : 1u);
    EXPECT_EQ(t.boundary_edges == 0, closed);  // closed: watertight
    EXPECT_EQ(t.unreferenced, 0u);
    EXPECT_EQ(t.euler, closed ? 0 : 1);
  }
  {
    SynthOptions o = opts(100000, closed, 5);
    o.holes = 12;
    CollectSink sink;
    const SynthStats s = synthesize_scan(sink, o);
    EXPECT_EQ(s.holes, 12u);
    const Topology t = check_topology(s.vertices, sink.indices);
    EXPECT_TRUE(t.ok) << t.problem;
    EXPECT_EQ(t.boundary_loops, 12u + (closed ? 0 : 1));
    EXPECT_EQ(t.components, 1u);
  }
  {
    SynthOptions o = opts(1000, closed);
    o.holes = 1000;
    EXPECT_THROW(synth_counts(o), InvalidArgument);
  }
}

TEST_P(SynthModes, PositionsFloatExactAndBBox) {
  CollectSink sink;
  const SynthStats s = synthesize_scan(sink, opts(50000, GetParam(), 9));
  BBox box;
  for (uint64_t v = 0; v < sink.vertex_count(); ++v) {
    const double* p = &sink.positions[3 * v];
    for (int k = 0; k < 3; ++k) {
      ASSERT_TRUE(std::isfinite(p[k]));
      ASSERT_EQ(p[k], double(float(p[k])));
    }
    box.add(Vec3(p[0], p[1], p[2]));
  }
  EXPECT_EQ(box.min, s.bbox.min);
  EXPECT_EQ(box.max, s.bbox.max);
  EXPECT_FALSE(s.bbox.empty());
  EXPECT_GT(s.bbox.diagonal(), 1.0);
  EXPECT_TRUE(synth_counts(opts(50000, GetParam(), 9)).bbox.empty());
}

TEST_P(SynthModes, HeaderAndMetadata) {
  CollectSink sink;
  SynthOptions o = opts(5000, GetParam(), 17);
  synthesize_scan(sink, o);
  EXPECT_EQ(sink.header.source, "synth");
  EXPECT_EQ(sink.header.precision, Precision::Float32);
  ASSERT_EQ(sink.header.metadata.comments.size(), 1u);
  EXPECT_EQ(sink.header.metadata.comments[0], "generated by meshpipe synth seed=17 faces=5000");
  EXPECT_TRUE(sink.header.metadata.vertex_attributes.empty());
  EXPECT_TRUE(sink.header.metadata.face_attributes.empty());
  EXPECT_TRUE(sink.header.metadata.corner_attributes.empty());
}

TEST_P(SynthModes, SliversExist) {
  SynthOptions o = opts(100000, GetParam(), 4);
  CollectSink with;
  synthesize_scan(with, o);
  const uint64_t slivers = count_slivers(with, 1.0);
  // about sliver_fraction * faces, minus those that fell into holes
  EXPECT_GT(slivers, uint64_t(0.5 * o.sliver_fraction * double(with.face_count())));
  o.sliver_fraction = 0.0;
  CollectSink without;
  synthesize_scan(without, o);
  EXPECT_LT(count_slivers(without, 1.0), slivers / 10 + 1);
}

TEST_P(SynthModes, ProgressAndCancel) {
  SynthOptions o = opts(50000, GetParam());
  o.batch_size = 5000;
  std::vector<double> seen;
  o.progress = [&](double f) {
    seen.push_back(f);
    return true;
  };
  CollectSink sink;
  synthesize_scan(sink, o);
  ASSERT_FALSE(seen.empty());
  EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end()));
  EXPECT_GE(seen.front(), 0.0);
  EXPECT_DOUBLE_EQ(seen.back(), 1.0);

  int calls = 0;
  o.progress = [&](double) { return ++calls < 3; };
  CollectSink cancelled;
  EXPECT_THROW(synthesize_scan(cancelled, o), Cancelled);
  EXPECT_EQ(calls, 3);
  EXPECT_NE(cancelled.state, 3);  // no end()
}

INSTANTIATE_TEST_SUITE_P(Synth, SynthModes, ::testing::Values(true, false),
                         [](const ::testing::TestParamInfo<bool>& p) {
                           return p.param ? "Closed" : "Open";
                         });

TEST(Synth, InvalidOptions) {
  SynthOptions o;
  o.faces = 10;
  EXPECT_THROW(synth_counts(o), InvalidArgument);
  o = SynthOptions();
  o.batch_size = 0;
  EXPECT_THROW(synth_counts(o), InvalidArgument);
  o = SynthOptions();
  o.sliver_fraction = 0.5;
  EXPECT_THROW(synth_counts(o), InvalidArgument);
  o = SynthOptions();
  o.noise = -1;
  EXPECT_THROW(synth_counts(o), InvalidArgument);
  o = SynthOptions();
  o.holes = -2;
  EXPECT_THROW(synth_counts(o), InvalidArgument);
  DiscardSink sink;
  o = SynthOptions();
  o.faces = 0;
  EXPECT_THROW(synthesize_scan(sink, o), InvalidArgument);
}

TEST(Synth, ConstantMemory) {
  // Warm up allocator and lazily built tables with a small run first.
  {
    DiscardSink warm;
    synthesize_scan(warm, opts(10000, true));
  }
  for (bool closed : {true, false}) {
    DiscardSink sink;
    const long before = DiscardSink::rss_kb();
    ASSERT_GT(before, 0);
    const SynthStats s = synthesize_scan(sink, opts(2000000, closed));
    EXPECT_EQ(sink.faces_seen, s.faces);
    EXPECT_EQ(sink.vertices_seen, s.vertices);
    const long grown_kb = sink.peak_kb - before;
    EXPECT_LT(grown_kb, 20 * 1024) << "RSS grew by " << grown_kb << " kB";
  }
}

// The shuffled copy has the same faces over the same positions, numbered far from the input.
TEST(Synth, ShuffledVerticesKeepEveryFaceAndScatterTheNumbers) {
  SynthOptions so;
  so.faces = 20000;
  so.holes = 2;
  HalfedgeMesh m;
  MeshBuilder b(m);
  synthesize_scan(b, so);
  const HalfedgeMesh s = shuffled_vertices(m, 7);
  ASSERT_EQ(s.n_vertices(), m.n_vertices());
  ASSERT_EQ(s.n_faces(), m.n_faces());
  EXPECT_TRUE(s.check_topology().ok());
  size_t moved = 0;
  for (Vertex v : m.vertices()) moved += s.position(v) != m.position(v);
  EXPECT_GT(moved, m.n_vertices() * 9 / 10);
  auto corners = [](const HalfedgeMesh& x, Face f) {
    std::vector<Vec3> c;
    for (Vertex v : x.vertices(f)) c.push_back(x.position(v));
    return c;
  };
  for (Face f : m.faces()) ASSERT_EQ(corners(s, f), corners(m, f)) << f.idx();
  // the same seed, the same order
  const HalfedgeMesh again = shuffled_vertices(m, 7);
  for (Vertex v : m.vertices()) ASSERT_EQ(again.position(v), s.position(v));
}

}  // namespace
}  // namespace meshpipe
