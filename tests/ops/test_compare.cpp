// The Metro-style comparison: exact distances where they are known (a plane and its offset),
// the same figures whatever the chunking of the measured-against surface, and each query's
// nearest distance against a brute-force search over every triangle.
#include <gtest/gtest.h>

#include <filesystem>
#include <random>

#include <tbb/global_control.h>

#include "core/geometry.h"
#include "ooc/chunked_mesh.h"
#include "ooc/io/mesh_io.h"
#include "ops/compare.h"
#include "ops/simplify.h"
#include "ops_test_util.h"
#include "tools/synth.h"

namespace fs = std::filesystem;
using namespace meshpipe;

namespace {

/// An n x n grid of squares (two triangles each) over [0, size]^2 at height z, with each
/// vertex's height moved by up to `noise` (a fixed seed).
HalfedgeMesh grid(int n, double size, double z, double noise = 0, uint64_t seed = 1) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> U(-noise, noise);
  HalfedgeMesh m;
  std::vector<Vertex> v;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i)
      v.push_back(m.add_vertex(Vec3(size * i / n, size * j / n, z + (noise > 0 ? U(rng) : 0.0))));
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const Vertex a = v[j * (n + 1) + i], b = v[j * (n + 1) + i + 1], c = v[(j + 1) * (n + 1) + i],
                   d = v[(j + 1) * (n + 1) + i + 1];
      m.add_triangle(a, b, d);
      m.add_triangle(a, d, c);
    }
  return m;
}

/// A unit sphere of `rings` x 2 `rings` quads (two triangles each), its vertices on the sphere.
HalfedgeMesh sphere(int rings) {
  HalfedgeMesh m;
  const int seg = 2 * rings;
  std::vector<Vertex> v;
  const Vertex north = m.add_vertex(Vec3(0, 0, 1)), south = m.add_vertex(Vec3(0, 0, -1));
  for (int i = 1; i < rings; ++i)
    for (int j = 0; j < seg; ++j) {
      const double th = M_PI * i / rings, ph = 2 * M_PI * j / seg;
      v.push_back(m.add_vertex(
          Vec3(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th))));
    }
  auto at = [&](int i, int j) { return v[(i - 1) * seg + (j % seg)]; };
  for (int j = 0; j < seg; ++j) {
    m.add_triangle(north, at(1, j), at(1, j + 1));
    m.add_triangle(south, at(rings - 1, j + 1), at(rings - 1, j));
    for (int i = 1; i + 1 < rings; ++i) {
      m.add_triangle(at(i, j), at(i + 1, j), at(i + 1, j + 1));
      m.add_triangle(at(i, j), at(i + 1, j + 1), at(i, j + 1));
    }
  }
  return m;
}

/// The distance from p to the nearest triangle of m, by trying every triangle.
double brute_distance(const HalfedgeMesh& m, const Vec3& p) {
  double best = std::numeric_limits<double>::infinity();
  for (Face f : m.faces()) {
    std::vector<Vec3> c;
    for (Vertex v : m.vertices(f)) c.push_back(m.position(v));
    for (size_t k = 1; k + 1 < c.size(); ++k)
      best = std::min(best, point_triangle_distance2(p, c[0], c[k], c[k + 1]));
  }
  return std::sqrt(best);
}

}  // namespace

TEST(Compare, APlaneAndItsOffsetAreThatFarApartEverywhere) {
  const double h = 0.0125;
  const ChunkedMesh a = ChunkedMesh::from_mesh(grid(20, 1.0, 0.0));
  const ChunkedMesh b = ChunkedMesh::from_mesh(grid(7, 1.0, h));
  CompareOptions co;
  co.samples = 20000;
  const CompareResult r = compare_meshes(a, b, co);
  for (const DistanceStats* d : {&r.a_to_b, &r.b_to_a, &r.symmetric}) {
    EXPECT_GE(d->samples, 20000u * 0.9);
    EXPECT_NEAR(d->max, h, 1e-12) << to_text(r);
    EXPECT_NEAR(d->mean, h, 1e-12) << to_text(r);
    EXPECT_NEAR(d->rms, h, 1e-12) << to_text(r);
  }
  EXPECT_NEAR(r.diagonal, std::sqrt(2.0 + h * h), 1e-12);
}

TEST(Compare, AMeshSampledInParallelBlocksGivesTheSameFiguresOnAnyThreads) {
  // a mesh file is one chunk: sampled densely, it is cut into blocks (in spatial order) that
  // run in parallel, each with random numbers of its own; the plane and its offset still
  // measure h everywhere, and the figures are the same bit for bit on one thread or two
  const double h = 0.0125;
  const ChunkedMesh a = ChunkedMesh::from_mesh(grid(40, 1.0, 0.0, 0.0));
  const ChunkedMesh b = ChunkedMesh::from_mesh(grid(9, 1.0, h));
  CompareOptions co;
  co.samples = 1000000;
  const CompareResult two = compare_meshes(a, b, co);
  for (const DistanceStats* d : {&two.a_to_b, &two.b_to_a}) {
    EXPECT_GE(d->samples, 1000000u * 0.9);
    EXPECT_NEAR(d->max, h, 1e-12) << to_text(two);
    EXPECT_NEAR(d->mean, h, 1e-12) << to_text(two);
  }
  const HalfedgeMesh bumpy = grid(50, 1.0, 0.0, 0.01, 5), other = grid(13, 1.0, 0.003, 0.02, 6);
  const ChunkedMesh x = ChunkedMesh::from_mesh(bumpy), y = ChunkedMesh::from_mesh(other);
  const CompareResult r2 = compare_meshes(x, y, co);
  CompareResult r1;
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    r1 = compare_meshes(x, y, co);
  }
  for (auto [d1, d2] : {std::pair{&r1.a_to_b, &r2.a_to_b}, std::pair{&r1.b_to_a, &r2.b_to_a}}) {
    EXPECT_EQ(d1->samples, d2->samples);
    EXPECT_EQ(d1->edge_samples, d2->edge_samples);
    EXPECT_EQ(d1->max, d2->max);
    EXPECT_EQ(d1->mean, d2->mean);
    EXPECT_EQ(d1->rms, d2->rms);
    EXPECT_EQ(d1->max_at, d2->max_at);
  }
  // and the bumpy sheet as a store of many chunks (sampled chunk by chunk, not in blocks)
  // finds the same largest distance, and a mean within the samples' noise
  const std::string file = test::temp_path("compare", "bumpy.ply");
  save_mesh(bumpy, file);
  const std::string store = test::import_test_store(file, test::temp_path("compare", "b.mps"), 256);
  ChunkedMesh chunked = ChunkedMesh::open(store, 64 << 20);
  ASSERT_GE(chunked.n_chunks(), 8u);
  const CompareResult rs = compare_meshes(chunked, y, co);
  EXPECT_NEAR(rs.a_to_b.max, r2.a_to_b.max, 1e-6 * r2.diagonal) << to_text(rs) << to_text(r2);
  EXPECT_NEAR(rs.a_to_b.mean, r2.a_to_b.mean, 0.01 * r2.a_to_b.mean);
  fs::remove_all(store);
  fs::remove(file);
}

TEST(Compare, ThePlaneAndItsOffsetAtAnyScaleAndFarFromTheOrigin) {
  // the same figures relative to the size, from 2^-35 to 2^35 and 1e6 away from the origin
  // (the queries run relative to the centre); beyond what doubles' squares and Embree's
  // floats hold, an error naming the size instead of infinite or zero distances
  for (const int e : {-35, 0, 35}) {
    const double k = std::ldexp(1.0, e), h = 0.0125;
    HalfedgeMesh a = grid(20, 1.0, 0.0), b = grid(7, 1.0, h);
    for (HalfedgeMesh* m : {&a, &b})
      for (Vec3& p : m->positions()) p = k * p + Vec3(1e6 * k, 0, 0);
    CompareOptions co;
    co.samples = 20000;
    const CompareResult r =
        compare_meshes(ChunkedMesh::from_mesh(a), ChunkedMesh::from_mesh(b), co);
    EXPECT_NEAR(r.symmetric.max / k, h, 1e-6) << e;
    EXPECT_NEAR(r.symmetric.mean / k, h, 1e-6) << e;
  }
  for (const double k : {1e-20, 1e20}) {
    HalfedgeMesh a = grid(5, 1.0, 0.0);
    for (Vec3& p : a.positions()) p *= k;
    const ChunkedMesh view = ChunkedMesh::from_mesh(a);
    EXPECT_THROW(compare_meshes(view, view), InvalidArgument) << k;
  }
}

TEST(Compare, TheFiguresDoNotDependOnHowTheOtherSurfaceIsChunked) {
  // a bumpy sheet against a coarser, smaller bumpy sheet, the coarse one in memory and as a store
  // of many chunks: the samples on the fine one are the same, so must be every distance
  const HalfedgeMesh fine = grid(60, 1.0, 0.0, 0.01, 3);
  const std::string file = test::temp_path("compare", "coarse.ply");
  save_mesh(grid(17, 0.6, 0.002, 0.02, 4), file);    // (over a corner of the fine one)
  const HalfedgeMesh coarse = load_mesh(file).mesh;  // (as the store has it, to the bit)
  const std::string store = test::import_test_store(file, test::temp_path("compare", "c.mps"), 64);
  ChunkedMesh chunked = ChunkedMesh::open(store, 64 << 20);
  ASSERT_GT(chunked.n_chunks(), 4u);
  CompareOptions co;
  co.samples = 50000;
  const ChunkedMesh f = ChunkedMesh::from_mesh(fine), c = ChunkedMesh::from_mesh(coarse);
  const CompareResult one = compare_meshes(f, c, co), many = compare_meshes(f, chunked, co);
  EXPECT_EQ(one.a_to_b.samples, many.a_to_b.samples);
  EXPECT_EQ(chunked.n_faces(), coarse.n_faces());
  EXPECT_NEAR(one.a_to_b.max, many.a_to_b.max, 1e-12 * one.diagonal);
  EXPECT_NEAR(one.a_to_b.mean, many.a_to_b.mean, 1e-12 * one.diagonal);
  EXPECT_NEAR(one.a_to_b.rms, many.a_to_b.rms, 1e-12 * one.diagonal);
  EXPECT_GT(one.a_to_b.max, 0.0);
  // the fine sheet chunked too: each of its chunks queries only the coarse chunks near it,
  // and must find what the whole coarse sheet gives
  const std::string ffile = test::temp_path("compare", "fine.ply");
  save_mesh(fine, ffile);
  const std::string fstore =
      test::import_test_store(ffile, test::temp_path("compare", "f.mps"), 256);
  ChunkedMesh fchunked = ChunkedMesh::open(fstore, 64 << 20);
  ASSERT_GT(fchunked.n_chunks(), 8u);
  const CompareResult whole = compare_meshes(fchunked, c, co),
                      parts = compare_meshes(fchunked, chunked, co);
  EXPECT_EQ(whole.a_to_b.samples, parts.a_to_b.samples);
  EXPECT_NEAR(whole.a_to_b.max, parts.a_to_b.max, 1e-12 * one.diagonal);
  EXPECT_NEAR(whole.a_to_b.mean, parts.a_to_b.mean, 1e-12 * one.diagonal);
  EXPECT_NEAR(whole.a_to_b.mean, one.a_to_b.mean, 0.05 * one.a_to_b.mean);  // other samples
  fs::remove_all(fstore);
  fs::remove(ffile);
  fs::remove_all(store);
  fs::remove(file);
}

TEST(Compare, EachDistanceIsTheNearestTriangles) {
  // only the vertices are sampled (one area sample at most): the maximum over the fine sheet's
  // vertices must be the brute-force one, and the mean over them too
  const HalfedgeMesh fine = grid(24, 1.0, 0.0, 0.02, 7);
  const HalfedgeMesh coarse = grid(9, 1.0, 0.001, 0.03, 8);
  CompareOptions co;
  co.samples = 1;
  co.sample_edges = false;  // (and no climbs from the largest: the vertices' figures exactly)
  co.refine_max = false;
  const CompareResult r =
      compare_meshes(ChunkedMesh::from_mesh(fine), ChunkedMesh::from_mesh(coarse), co);
  double mx = 0, sum = 0;
  uint64_t n = 0;
  for (Vertex v : fine.vertices()) {
    const double d = brute_distance(coarse, fine.position(v));
    mx = std::max(mx, d);
    sum += d;
    ++n;
  }
  ASSERT_GE(r.a_to_b.samples, n);
  ASSERT_LE(r.a_to_b.samples, n + 1);
  if (r.a_to_b.samples == n) {
    EXPECT_NEAR(r.a_to_b.max, mx, 1e-12);
    EXPECT_NEAR(r.a_to_b.mean, sum / double(n), 1e-12);
  } else {  // the one area sample can only raise the maximum and add its own distance (< 0.1)
    EXPECT_GE(r.a_to_b.max, mx - 1e-12);
    const double extra = r.a_to_b.mean * double(r.a_to_b.samples) - sum;
    EXPECT_GE(extra, -1e-9);
    EXPECT_LT(extra, 0.1);
  }
  // and a run of queries far apart (the vertices of the coarse sheet, lifted): each exact
  co.samples = 1;
  HalfedgeMesh lifted = coarse;
  for (Vertex v : lifted.vertices()) lifted.position(v).z() += 0.25;
  const CompareResult up =
      compare_meshes(ChunkedMesh::from_mesh(lifted), ChunkedMesh::from_mesh(fine), co);
  double lmx = 0;
  for (Vertex v : lifted.vertices()) lmx = std::max(lmx, brute_distance(fine, lifted.position(v)));
  EXPECT_GE(up.a_to_b.max, lmx - 1e-12);
  EXPECT_LT(up.a_to_b.max, 0.25 + 0.1);
}

TEST(Compare, TheLargestDistanceIsFoundWhereItLiesOnAnEdge) {
  // A thin lens of two triangles inside a unit sphere, their corners on it: the sphere is
  // farthest from the lens at the middle of the long edge they share (a chord of 60 degrees,
  // 1 - cos 30 = 0.134 under the sphere), where area samples thin out. With the edges sampled
  // and the largest climbed from, the maximum is that point's distance; without, lower.
  const HalfedgeMesh ball = sphere(96);
  HalfedgeMesh lens;
  const double s30 = 0.5, c30 = std::sqrt(3.0) / 2;
  const Vertex p1 = lens.add_vertex(Vec3(-s30, 0, c30)), p2 = lens.add_vertex(Vec3(s30, 0, c30));
  const Vertex p3 = lens.add_vertex(Vec3(0, 0.05, 1).normalized());
  const Vertex p4 = lens.add_vertex(Vec3(0, -0.05, 1).normalized());
  lens.add_triangle(p1, p2, p3);
  lens.add_triangle(p2, p1, p4);
  const double peak = brute_distance(ball, Vec3(0, 0, c30));
  EXPECT_NEAR(peak, 1 - c30, 1e-3);  // (the sphere's facets are that close to it)
  const ChunkedMesh a = ChunkedMesh::from_mesh(ball), b = ChunkedMesh::from_mesh(lens);
  CompareOptions co;
  co.samples = 2000;
  const CompareResult full = compare_meshes(a, b, co);
  // (inside the faceted sphere nothing on the lens is farther than from the sphere itself)
  EXPECT_GE(full.b_to_a.max, peak - 1e-6 * peak) << to_text(full);
  EXPECT_LE(full.b_to_a.max, 1 - c30 + 1e-12) << to_text(full);
  EXPECT_GT(full.b_to_a.edge_samples, 0u);
  // and says where: the middle of the long edge, the point whose distance it is
  EXPECT_LT((full.b_to_a.max_at - Vec3(0, 0, c30)).norm(), 1e-3) << full.b_to_a.max_at.transpose();
  EXPECT_NEAR(brute_distance(ball, full.b_to_a.max_at), full.b_to_a.max, 1e-6);
  // (the sphere's far side is farther from the lens: the symmetric maximum is there)
  EXPECT_NEAR(brute_distance(lens, full.a_to_b.max_at), full.a_to_b.max, 1e-6);
  ASSERT_GT(full.a_to_b.max, full.b_to_a.max);
  EXPECT_EQ(full.symmetric.max_at, full.a_to_b.max_at);
  EXPECT_NE(to_text(full).find("largest distance at"), std::string::npos);
  co.sample_edges = false;
  co.refine_max = false;
  const CompareResult plain = compare_meshes(a, b, co);
  EXPECT_EQ(plain.b_to_a.edge_samples, 0u);
  EXPECT_EQ(plain.b_to_a.samples, full.b_to_a.samples);   // the same area samples,
  EXPECT_DOUBLE_EQ(plain.b_to_a.mean, full.b_to_a.mean);  // the same mean
  EXPECT_LT(plain.b_to_a.max, 0.99 * peak) << to_text(plain);
  // the edges alone find it within their spacing, the climbs alone within theirs
  co.sample_edges = true;
  EXPECT_GT(compare_meshes(a, b, co).b_to_a.max, 0.995 * peak);
}

TEST(Compare, TheLargestDistanceDoesNotDependOnTheSampleCount) {
  // the bunny simplified to 10%: its largest distance is a point next to an edge, which area
  // samples alone found only as close as their spacing (0.215% of the diagonal with 0.7M
  // samples, 0.230% with 10M); with the edges and the climbs from seeds spread over many
  // faces, 0.1M samples find what the default and 0.3M do
  if (!fs::exists(test::bunny_path())) GTEST_SKIP();
  const ChunkedMesh original = ChunkedMesh::load(test::bunny_path());
  HalfedgeMesh m = load_mesh(test::bunny_path()).mesh;
  SimplifyOptions o;
  o.ratio = 0.1;
  simplify(m, nullptr, o);
  const ChunkedMesh simplified = ChunkedMesh::from_mesh(m);
  // (0: the default, 10 a face; climbing from only the 16 largest samples missed the peak
  // there, 0.206% against 0.217% at 0.3M)
  std::vector<double> mx;
  for (uint64_t n : {0u, 100000u, 300000u}) {
    CompareOptions co;
    co.samples = n;
    mx.push_back(compare_meshes(original, simplified, co).symmetric.max);
  }
  EXPECT_NEAR(mx[0], mx[2], 1e-4 * mx[2]);
  EXPECT_NEAR(mx[1], mx[2], 1e-4 * mx[2]);
}
