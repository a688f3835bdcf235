// Simplification: exact small cases (a plane collapses to a few triangles of the same area),
// locks kept bit for bit, boundary loops kept when locked, closed inputs stay closed, the
// quality guards, and the chunked passes against the in-memory result on the bunny.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <mutex>
#include <random>
#include <set>

#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include "core/mesh_builder.h"
#include "ooc/chunked_mesh.h"
#include "ooc/export.h"
#include "ooc/import/importer.h"
#include "ooc/io/mesh_io.h"
#include "ooc/io/ply_io.h"
#include "ooc/store/store.h"
#include "ops/compare.h"
#include "ops/components.h"
#include "ops/select.h"
#include "ops/simplify.h"
#include "ops/simplify_qem.h"
#include "ops_test_util.h"
#include "tools/synth.h"

namespace fs = std::filesystem;
using namespace meshpipe;

namespace {

std::string tmp(const std::string& name) {
  return test::temp_path("simp", name);
}
std::string bunny() {
  return test::bunny_path();
}

/// A fresh store of `input` in chunks of about `chunk_faces` faces; returns its path.
std::string import_store(const std::string& input, const std::string& name, uint32_t chunk_faces) {
  return test::import_test_store(input, tmp(name), chunk_faces);
}

/// The bunny simplified in memory with `o` (what simplify() did in `r`, if given).
HalfedgeMesh simplified_bunny(const SimplifyOptions& o, SimplifyResult* r = nullptr) {
  HalfedgeMesh m = load_mesh(bunny()).mesh;
  const SimplifyResult res = simplify(m, nullptr, o);
  if (r) *r = res;
  return m;
}

/// A scan-like mesh of about `faces` faces (tools/synth), built in memory: closed, or with
/// the generator's holes (whose vertices stay unreferenced, as in real scans).
HalfedgeMesh synth_scan(uint64_t faces, uint64_t seed, bool closed) {
  SynthOptions so;
  so.faces = faces;
  if (closed) so.holes = 0;
  so.seed = seed;
  HalfedgeMesh m;
  MeshBuilder b(m);
  synthesize_scan(b, so);
  return m;
}
HalfedgeMesh closed_scan(uint64_t faces, uint64_t seed) {
  return synth_scan(faces, seed, true);
}

/// A closed scan of about `faces` faces (closed_scan) as a store `name`.mps in chunks of about
/// `chunk_faces` faces (through the file `name`.ply).
std::string closed_scan_store(uint64_t faces, uint64_t seed, const std::string& name,
                              uint32_t chunk_faces) {
  const std::string ply = tmp(name + ".ply");
  save_mesh(closed_scan(faces, seed), ply);
  return import_store(ply, name + ".mps", chunk_faces);
}

HalfedgeMesh grid(int n, double size = 1.0) {
  HalfedgeMesh m;
  std::vector<Vertex> v;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) v.push_back(m.add_vertex(Vec3(size * i / n, size * j / n, 0)));
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      Vertex a = v[j * (n + 1) + i], b = v[j * (n + 1) + i + 1], c = v[(j + 1) * (n + 1) + i],
             d = v[(j + 1) * (n + 1) + i + 1];
      m.add_triangle(a, b, d);
      m.add_triangle(a, d, c);
    }
  return m;
}

/// grid(n) with a bump, so that collapses have a cost and placements move.
HalfedgeMesh bumpy_grid(int n) {
  HalfedgeMesh m = grid(n);
  for (Vertex v : m.vertices()) {
    Vec3 p = m.position(v);
    p.z() = 0.1 * std::sin(6 * p.x()) * std::cos(5 * p.y());
    m.position(v) = p;
  }
  return m;
}

double area(const HalfedgeMesh& m) {
  double a = 0;
  for (Face f : m.faces()) {
    std::vector<Vec3> p;
    for (Vertex v : m.vertices(f)) p.push_back(m.position(v));
    a += 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).norm();
  }
  return a;
}

uint64_t boundary_edges(const HalfedgeMesh& m) {
  uint64_t n = 0;
  for (Edge e : m.edges()) n += m.is_boundary(e);
  return n;
}

uint64_t boundary_loops(const HalfedgeMesh& m) {
  std::vector<uint8_t> seen(m.halfedges_size(), 0);
  uint64_t loops = 0;
  for (Halfedge h : m.halfedges()) {
    if (!m.is_boundary(h) || seen[h.idx()]) continue;
    ++loops;
    for (Halfedge x = h; !seen[x.idx()]; x = m.next_halfedge(x)) seen[x.idx()] = 1;
  }
  return loops;
}

std::set<std::array<double, 3>> positions(const HalfedgeMesh& m) {
  std::set<std::array<double, 3>> s;
  for (Vertex v : m.vertices()) {
    const Vec3& p = m.position(v);
    s.insert({p.x(), p.y(), p.z()});
  }
  return s;
}

/// A random selection of movable vertices: one in `one_in` locked (rng() % one_in == 0, rng
/// seeded with `seed`), the locked ones' positions added to `locked`.
std::vector<uint8_t> random_locks(const HalfedgeMesh& m, uint32_t seed, uint32_t one_in,
                                  std::set<std::array<double, 3>>& locked) {
  std::vector<uint8_t> movable(m.vertices_size());
  std::mt19937 rng(seed);
  for (Vertex v : m.vertices()) {
    movable[v.idx()] = rng() % one_in != 0;
    if (!movable[v.idx()]) locked.insert({m.position(v).x(), m.position(v).y(), m.position(v).z()});
  }
  return movable;
}

/// Interior edges whose two faces turn back on each other: the cosine of their normals below
/// `cos_limit` (triangles).
size_t folds(const HalfedgeMesh& m, double cos_limit) {
  auto normal = [&](Face f) {
    std::vector<Vec3> c;
    for (Vertex v : m.vertices(f)) c.push_back(m.position(v));
    return Vec3((c[1] - c[0]).cross(c[2] - c[0]).normalized());
  };
  size_t n = 0;
  for (Edge e : m.edges())
    if (!m.is_boundary(e) && normal(m.face(e, 0)).dot(normal(m.face(e, 1))) < cos_limit) ++n;
  return n;
}

}  // namespace

TEST(Simplify, NoCollapseFoldsTheSurface) {
  // the bunny has no two faces turned back on each other by more than 154 degrees (cosine
  // -0.9); collapses make none (without the check some, and such fins were the largest
  // distances at about 1%: 1.98% of the diagonal at 0.9%, 0.85% with it)
  if (!fs::exists(bunny())) GTEST_SKIP();
  ASSERT_EQ(folds(load_mesh(bunny()).mesh, -0.9), 0u);
  for (double ratio : {0.1, 0.02, 0.009}) {
    SimplifyOptions o;
    o.ratio = ratio;
    o.fit_iterations = 0;  // (the fitting moves vertices after the collapses: not checked)
    const HalfedgeMesh m = simplified_bunny(o);
    EXPECT_TRUE(m.check_topology().ok());
    EXPECT_EQ(folds(m, -0.9), 0u) << ratio;
  }
}

TEST(Simplify, NoComponentVanishes) {
  // a scan's small pieces beside a surface: lone triangles, strips, a closed tetrahedron.
  // Simplified as far as it goes (in memory, greedy and in batched passes, and as a store),
  // every piece keeps at least a triangle: a collapse whose triangle has all three edges on
  // a boundary would remove the piece (lone triangles used to vanish, with their vertices)
  for (int n : {12, 120}) {  // (120: enough faces for the batched passes)
    HalfedgeMesh m = bumpy_grid(n);
    const double far = 10.0;
    auto v = [&](double x, double y, double z) { return m.add_vertex(Vec3(far + x, y, z)); };
    for (int i = 0; i < 5; ++i) {  // lone triangles
      const double y = 2.0 * i;
      m.add_triangle(v(0, y, 0), v(1, y, 0), v(0, y + 1, 0));
    }
    for (int i = 0; i < 3; ++i) {  // strips of four triangles
      const double x = 3.0 + 2.0 * i;
      Vertex a[5], b[5];
      for (int k = 0; k < 5; ++k) a[k] = v(x, k, 0), b[k] = v(x + 1, k, 0.1 * k);
      for (int k = 0; k < 4; ++k) {
        m.add_triangle(a[k], b[k], b[k + 1]);
        m.add_triangle(a[k], b[k + 1], a[k + 1]);
      }
    }
    {  // a closed tetrahedron
      const Vertex a = v(20, 0, 0), b = v(21, 0, 0), c = v(20, 1, 0), d = v(20, 0, 1);
      m.add_triangle(a, c, b);
      m.add_triangle(a, b, d);
      m.add_triangle(b, c, d);
      m.add_triangle(a, d, c);
    }
    const uint64_t pieces = connected_components(ChunkedMesh::from_mesh(m)).n_components;
    ASSERT_EQ(pieces, 10u);
    HalfedgeMesh s = m;
    SimplifyOptions o;
    o.n_faces = 1;
    simplify(s, nullptr, o);
    EXPECT_TRUE(s.check_topology().ok());
    EXPECT_EQ(connected_components(ChunkedMesh::from_mesh(s)).n_components, pieces) << n;
    EXPECT_GE(s.n_faces(), 5u + 3u + 4u + 1u) << n;
    if (n == 120) {
      const std::string ply = tmp("pieces.ply");
      save_mesh(m, ply);
      const std::string store = import_store(ply, "pieces.mps", 2000);
      ChunkedMesh cm = ChunkedMesh::open(store, 1 << 20);
      ASSERT_GT(cm.n_chunks(), 4u);
      simplify(cm, nullptr, o);
      EXPECT_EQ(connected_components(cm).n_components, pieces);
      fs::remove_all(store);
      fs::remove(ply);
    }
  }
}

/// A messy scan-like mesh from `seed`: a noisy grid (some flat, some wavy) with holes, and the
/// defects of real scans added at random: duplicate and flipped duplicate faces, fins on an
/// edge (non-manifold), faces with a repeated corner, duplicate vertices, zero-area slivers,
/// bowties at a vertex, stray points; sometimes in tiny or huge units far from the origin.
HalfedgeMesh messy_mesh(uint64_t seed, int max_side) {
  std::mt19937_64 rng(seed);
  auto U = [&](double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); };
  auto I = [&](int a, int b) { return std::uniform_int_distribution<int>(a, b)(rng); };
  const int W = I(2, max_side), H = I(2, max_side);
  const bool wavy = I(0, 1);
  std::vector<Vec3> P;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x)
      P.push_back(Vec3(x + (I(0, 3) == 0 ? U(-0.4, 0.4) : 0.0), y,
                       wavy ? 0.5 * std::sin(0.3 * x) * std::cos(0.2 * y) : 0.0));
  std::vector<std::array<uint64_t, 3>> T;
  const double hole = U(0, 0.3);
  for (int y = 0; y + 1 < H; ++y)
    for (int x = 0; x + 1 < W; ++x) {
      const uint64_t a = uint64_t(y) * W + x, b = a + 1, c = a + W, d = c + 1;
      if (U(0, 1) > hole) T.push_back({a, b, d});
      if (U(0, 1) > hole) T.push_back({a, d, c});
    }
  for (int k = I(0, 40); k > 0 && !T.empty(); --k) {
    const auto t = T[I(0, int(T.size()) - 1)];
    const uint64_t n = P.size();
    switch (I(0, 7)) {
      case 0:
        T.push_back(t);
        break;
      case 1:
        T.push_back({t[0], t[2], t[1]});
        break;
      case 2:
        P.push_back(P[t[0]] + Vec3(0, 0, 1)), T.push_back({t[0], t[1], n});
        break;
      case 3:
        T.push_back({t[0], t[0], t[1]});
        break;
      case 4:
        P.push_back(P[t[1]]), T.push_back({t[0], n, t[2]});
        break;
      case 5:
        P.push_back(P[t[0]]);
        break;
      case 6:
        P.push_back(0.5 * (P[t[0]] + P[t[1]])), T.push_back({t[0], t[1], n});
        break;
      default:
        P.push_back(P[t[0]] + Vec3(0.3, 0.3, 0.5)), P.push_back(P[t[0]] + Vec3(-0.3, 0.3, 0.5));
        T.push_back({t[0], n, n + 1});
    }
  }
  if (I(0, 3) == 0) {
    const double scale = std::pow(10.0, U(-6, 6));
    const Vec3 origin(U(-1e6, 1e6), U(-1e6, 1e6), 0);
    for (Vec3& p : P) p = p * scale + origin;
  }
  HalfedgeMesh m;
  for (const Vec3& p : P) m.add_vertex(p);
  std::vector<uint64_t> off{0}, ind;
  for (const auto& t : T) {
    ind.insert(ind.end(), t.begin(), t.end());
    off.push_back(ind.size());
  }
  m.build_from_polygons(off.data(), ind.data(), off.size() - 1);
  return m;
}

TEST(Simplify, MessyMeshesGiveValidMeshesThatKeepTheirLocksAndPieces) {
  // random targets, guards and locks on random messy meshes (fixed seeds), in memory (small
  // and in the batched passes) and as stores of small chunks: the result is a valid mesh, no
  // larger than the input, with every piece, every locked position and finite positions
  for (uint64_t seed = 1; seed <= 36; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    HalfedgeMesh m = messy_mesh(seed, seed % 9 == 0 ? 180 : 50);
    if (m.n_faces() == 0) continue;
    const bool as_store = seed % 3 == 0;
    const std::string ply = tmp("messy.ply"), store = tmp("messy.mps"), out = tmp("messy_out.ply");
    if (as_store) {  // (the input as the store sees it: the file's single precision)
      save_mesh(m, ply);
      m = load_mesh(ply).mesh;
    }
    std::mt19937_64 rng(seed * 7919);
    auto U = [&](double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); };
    auto I = [&](int a, int b) { return std::uniform_int_distribution<int>(a, b)(rng); };
    SimplifyOptions o;
    switch (I(0, 2)) {
      case 0:
        o.ratio = std::pow(10.0, U(-3, 0));
        break;
      case 1:
        o.n_faces = uint64_t(I(1, int(m.n_faces())));
        break;
      default:
        o.n_vertices = uint64_t(I(1, int(m.n_vertices())));
    }
    o.lock_boundary = I(0, 1);
    if (I(0, 3) == 0) o.aspect_ratio = U(2, 20);
    if (I(0, 3) == 0) o.normal_deviation = U(5, 60);
    if (I(0, 4) == 0) o.max_valence = unsigned(I(4, 10));
    if (I(0, 3) == 0) o.cost = SimplifyCost::kQuadric;
    std::set<std::array<double, 3>> locked;
    std::vector<uint8_t> movable;
    if (I(0, 2) == 0 && !as_store) movable = random_locks(m, uint32_t(seed), 5, locked);
    if (o.lock_boundary)
      for (Vertex v : m.vertices())
        if (m.is_boundary(v))
          locked.insert({m.position(v).x(), m.position(v).y(), m.position(v).z()});
    o.keep_unreferenced = I(0, 1);
    // every piece stays; the stray points (each a piece of its own) only if kept
    uint64_t pieces = connected_components(ChunkedMesh::from_mesh(m)).n_components;
    if (!o.keep_unreferenced) {               // (a locked stray point goes as the others)
      std::set<std::array<double, 3>> still;  // where a locked vertex that a face uses is
      for (Vertex v : m.vertices()) {
        pieces -= m.is_isolated(v);
        const bool lock =
            (!movable.empty() && !movable[v.idx()]) || (o.lock_boundary && m.is_boundary(v));
        if (lock && !m.is_isolated(v))
          still.insert({m.position(v).x(), m.position(v).y(), m.position(v).z()});
      }
      locked = still;
    }
    HalfedgeMesh s = m;
    try {
      if (!as_store) {
        simplify(s, movable.empty() ? nullptr : &movable, o);
      } else {
        import_store(ply, "messy.mps", uint32_t(I(64, 2048)));
        {
          ChunkedMesh cm = ChunkedMesh::open(store, uint64_t(I(1, 16)) << 20);
          simplify(cm, nullptr, o);
          cm.for_each_chunk([&](const Chunk& ch) { EXPECT_TRUE(ch.mesh.check_topology().ok()); });
          cm.commit();
        }
        export_store(store, out);
        s = load_mesh(out).mesh;
        fs::remove_all(store);
        fs::remove(ply);
        fs::remove(out);
      }
    } catch (const InvalidArgument& e) {
      // refused only for a vertex target below the stray points' count
      EXPECT_NE(o.n_vertices, 0u) << e.what();
      continue;
    }
    EXPECT_TRUE(s.check_topology().ok());
    EXPECT_LE(s.n_faces(), m.n_faces());
    EXPECT_EQ(connected_components(ChunkedMesh::from_mesh(s)).n_components, pieces);
    const auto after = positions(s);
    for (const auto& p : locked) ASSERT_TRUE(after.count(p)) << "a locked vertex moved or went";
    for (const auto& p : after)
      ASSERT_TRUE(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]));
  }
}

TEST(Simplify, PlaneCollapsesToAFewTrianglesOfTheSameArea) {
  HalfedgeMesh m = grid(30);
  SimplifyOptions o;
  o.n_faces = 1;
  o.max_error = 1e-9;  // as far as it goes without changing the shape
  SimplifyResult r = simplify(m, nullptr, o);
  EXPECT_EQ(r.faces_before, 1800u);
  EXPECT_LE(m.n_faces(), 4u);
  EXPECT_TRUE(m.check_topology().ok());
  EXPECT_NEAR(area(m), 1.0, 1e-12);  // the square keeps its shape: corners and straight sides
  for (Vertex v : m.vertices()) EXPECT_EQ(m.position(v).z(), 0.0);
  EXPECT_EQ(boundary_loops(m), 1u);
  EXPECT_LT(r.max_error, 1e-12);
}

TEST(Simplify, ANonFinitePositionIsRefusedByNameAndNothingChanges) {
  for (const double bad : {std::nan(""), std::numeric_limits<double>::infinity()}) {
    HalfedgeMesh m = bumpy_grid(20);
    m.position(m.vertex_handle(37)) = Vec3(0.5, bad, 0.1);
    const Vec3 stray = Vec3(bad, bad, bad);
    m.add_vertex(stray);  // unused by any face: not in the way
    const HalfedgeMesh before = m;
    SimplifyOptions o;
    o.keep_unreferenced = true;  // (what this test is about keeps them)
    o.ratio = 0.1;
    try {
      simplify(m, nullptr, o);
      ADD_FAILURE() << "a mesh with a non-finite position was simplified";
    } catch (const InvalidArgument& e) {
      EXPECT_NE(std::string(e.what()).find("vertex 37 has a non-finite position"),
                std::string::npos)
          << e.what();
    }
    EXPECT_EQ(m.n_faces(), before.n_faces());
    EXPECT_EQ(m.n_vertices(), before.n_vertices());
    for (Vertex v : m.vertices()) {
      if (v.idx() == 37 || v.idx() + 1 == m.vertices_size()) continue;  // (NaN != NaN)
      ASSERT_EQ(m.position(v), before.position(v));
    }
    // the same mesh in chunks (in memory): refused before any chunk changes
    ChunkedMesh cm = ChunkedMesh::from_mesh(before);
    const uint64_t faces = cm.n_faces();
    EXPECT_THROW(simplify(cm, nullptr, o), InvalidArgument);
    EXPECT_EQ(cm.n_faces(), faces);
    // and with the vertex moved back to a finite place, it simplifies, the stray point kept
    m.position(m.vertex_handle(37)) = Vec3(0.5, 0.5, 0.1);
    simplify(m, nullptr, o);
    EXPECT_LE(m.n_faces(), before.n_faces() / 10 + 1);
    EXPECT_TRUE(m.check_topology().ok());
    size_t non_finite = 0;
    for (Vertex v : m.vertices()) non_finite += !std::isfinite(m.position(v).x());
    EXPECT_EQ(non_finite, 1u);
  }
}

TEST(Simplify, LockedVerticesKeepTheirPositionsBitForBit) {
  HalfedgeMesh m = bumpy_grid(40);
  std::set<std::array<double, 3>> locked;
  const std::vector<uint8_t> movable = random_locks(m, 3, 2, locked);
  SimplifyOptions o;
  o.ratio = 0.2;
  SimplifyResult r = simplify(m, &movable, o);
  EXPECT_GT(r.collapses, 100u);
  auto after = positions(m);
  for (auto& p : locked) ASSERT_TRUE(after.count(p)) << "a locked vertex moved or went";
  EXPECT_TRUE(m.check_topology().ok());
}

TEST(Simplify, AGeoreferencedScanSimplifiesAsWellAsOneAtTheOrigin) {
  // The bunny as a 15 m object in UTM coordinates (doubles): the quadrics are taken relative
  // to its centre, so it comes out as near its input as the same bunny at the origin (in
  // absolute coordinates: 2.4x the mean distance, 2.9x the largest), its locked vertices
  // keep their coordinates bit for bit, and it is written back in doubles (it was written
  // in floats: 0.5 m steps there).
  if (!fs::exists(bunny())) GTEST_SKIP();
  const Vec3 utm(512345.0, 5234567.0, 312.0);
  HalfedgeMesh at0 = load_mesh(bunny()).mesh;
  for (Vec3& p : at0.positions()) p *= 100;
  at0.set_precision(Precision::Float64);
  HalfedgeMesh geo = at0;
  for (Vec3& p : geo.positions()) p += utm;
  // (and a stray point at the origin, as scans have: no face uses it, it must not set the frame)
  geo.add_vertex(Vec3::Zero());
  at0.add_vertex(-utm);
  const ChunkedMesh in0 = ChunkedMesh::from_mesh(at0), in_geo = ChunkedMesh::from_mesh(geo);
  std::set<std::array<double, 3>> rim;  // the boundary, locked
  for (Vertex v : geo.vertices())
    if (geo.is_boundary(v))
      rim.insert({geo.position(v).x(), geo.position(v).y(), geo.position(v).z()});
  ASSERT_GT(rim.size(), 100u);
  SimplifyOptions o;
  o.keep_unreferenced = true;  // (what this test is about keeps them)
  o.ratio = 0.1;
  o.lock_boundary = true;
  simplify(at0, nullptr, o);
  simplify(geo, nullptr, o);
  EXPECT_EQ(geo.n_faces(), at0.n_faces());
  const auto after = positions(geo);
  for (const auto& p : rim) ASSERT_TRUE(after.count(p)) << "a locked vertex moved";
  CompareOptions co;
  co.samples = 300000;
  const CompareResult e0 = compare_meshes(in0, ChunkedMesh::from_mesh(at0), co);
  const CompareResult eg = compare_meshes(in_geo, ChunkedMesh::from_mesh(geo), co);
  EXPECT_LT(eg.symmetric.mean, 1.05 * e0.symmetric.mean) << to_text(eg) << to_text(e0);
  EXPECT_LT(eg.symmetric.max, 1.1 * e0.symmetric.max) << to_text(eg) << to_text(e0);
  // written and read back: the same positions
  EXPECT_EQ(geo.precision(), Precision::Float64);
  const std::string out = tmp("geo.ply");
  save_mesh(geo, out);
  const HalfedgeMesh back = load_mesh(out).mesh;
  ASSERT_EQ(back.n_vertices(), geo.n_vertices());
  EXPECT_EQ(positions(back), positions(geo));
  fs::remove(out);
}

TEST(Simplify, AnyUnitGivesTheSameResult) {
  // The engine works at a scale of its own (a power of two): a mesh in tiny or huge units
  // simplifies exactly as the same mesh at an ordinary size, scaled (the volume cost goes as
  // the sixth power of the size: at 1e-200 every cost underflowed and nothing collapsed, at
  // 1e200 they overflowed and the run stopped at half the faces).
  const HalfedgeMesh base = bumpy_grid(40);
  SimplifyOptions o;
  o.keep_unreferenced = true;  // (what this test is about keeps them)
  o.ratio = 0.1;
  HalfedgeMesh ref = base;
  const SimplifyResult r0 = simplify(ref, nullptr, o);
  ASSERT_NEAR(double(ref.n_faces()), 0.1 * base.n_faces(), 0.01 * base.n_faces());
  for (const int e : {-600, -100, 100, 600}) {
    HalfedgeMesh m = base;
    for (Vec3& p : m.positions()) p = std::ldexp(1.0, e) * p;
    const SimplifyResult r = simplify(m, nullptr, o);
    ASSERT_EQ(m.n_faces(), ref.n_faces()) << "2^" << e;
    EXPECT_EQ(r.max_error, std::ldexp(r0.max_error, e));
    for (Vertex v : ref.vertices())
      ASSERT_EQ(m.position(v), std::ldexp(1.0, e) * ref.position(v)) << "2^" << e;
  }
  {  // a stray point far away (no face uses it) changes nothing
    HalfedgeMesh m = base;
    m.add_vertex(Vec3(1e30, 0, 0));
    simplify(m, nullptr, o);
    ASSERT_EQ(m.n_faces(), ref.n_faces());
    for (Vertex v : ref.vertices()) ASSERT_EQ(m.position(v), ref.position(v));
    ASSERT_EQ(m.n_vertices(), ref.n_vertices() + 1);  // (kept, as the last vertex)
    EXPECT_EQ(m.position(m.vertex_handle(uint32_t(m.vertices_size() - 1))), Vec3(1e30, 0, 0));
  }
  for (const double k : {1e-200, 1e200}) {  // and not a power of two: near the target alike
    HalfedgeMesh m = base;
    for (Vec3& p : m.positions()) p *= k;
    const SimplifyResult r = simplify(m, nullptr, o);
    EXPECT_NEAR(double(m.n_faces()), double(ref.n_faces()), 0.01 * base.n_faces()) << k;
    EXPECT_GT(r.max_error, 0.5 * k * r0.max_error);
    EXPECT_LT(r.max_error, 2.0 * k * r0.max_error);
    EXPECT_TRUE(m.check_topology().ok());
  }
}

TEST(Simplify, TheFilesMaterialsAndCommentsSurvive) {
  // an OBJ with a material library and two materials, half the faces each: simplified in
  // memory and as a store, written back, it still names them (the faces' "material" property
  // indexes the names the file gave: dropping them lost every usemtl)
  const std::string in = tmp("mat.obj");
  {
    std::ofstream f(in);
    f << "# scanned by a test\nmtllib scan.mtl\n";
    const int n = 30;
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i <= n; ++i)
        f << "v " << i / double(n) << " " << j / double(n) << " "
          << 0.1 * std::sin(6.0 * i / n) * std::cos(5.0 * j / n) << "\n";
    for (int j = 0; j < n; ++j) {
      if (j == 0 || j == n / 2) f << "usemtl " << (j == 0 ? "bark" : "leaf") << "\n";
      for (int i = 0; i < n; ++i) {
        const int a = j * (n + 1) + i + 1;
        f << "f " << a << " " << a + 1 << " " << a + n + 2 << "\nf " << a << " " << a + n + 2 << " "
          << a + n + 1 << "\n";
      }
    }
  }
  auto check = [&](const std::string& out) {
    std::ifstream f(out);
    std::string line, all;
    while (std::getline(f, line)) all += line + "\n";
    EXPECT_NE(all.find("mtllib scan.mtl"), std::string::npos) << out;
    EXPECT_NE(all.find("usemtl bark"), std::string::npos) << out;
    EXPECT_NE(all.find("usemtl leaf"), std::string::npos) << out;
    EXPECT_NE(all.find("scanned by a test"), std::string::npos) << out;
  };
  SimplifyOptions o;
  o.ratio = 0.2;
  HalfedgeMesh m = load_mesh(in).mesh;
  simplify(m, nullptr, o);
  const std::string out = tmp("mat_out.obj");
  save_mesh(m, out);
  check(out);
  const std::string store = import_store(in, "mat.mps", 300);
  {
    ChunkedMesh cm = ChunkedMesh::open(store, 4 << 20);
    ASSERT_GT(cm.n_chunks(), 3u);
    simplify(cm, nullptr, o);
    cm.commit();
  }
  const std::string out2 = tmp("mat_store.obj");
  export_store(store, out2);
  check(out2);
  for (const std::string& f : {in, out, out2}) fs::remove(f);
  fs::remove_all(store);
}

TEST(Simplify, AGeoreferencedStoreSimplifiesAsWellAsOneAtTheOrigin) {
  // the same in chunks: each chunk's run is relative to its own centre, the seams (locked)
  // keep their coordinates bit for bit, so the chunks still meet; the result stays in doubles
  if (!fs::exists(bunny())) GTEST_SKIP();
  HalfedgeMesh m = load_mesh(bunny()).mesh;
  for (Vec3& p : m.positions()) p *= 100;
  m.set_precision(Precision::Float64);
  double err[2] = {0, 0}, mean[2] = {0, 0};
  for (int geo = 0; geo < 2; ++geo) {
    if (geo)
      for (Vec3& p : m.positions()) p += Vec3(512345.0, 5234567.0, 312.0);
    const std::string in = tmp("geo_in.ply");
    save_mesh(m, in);
    const std::string store = import_store(in, "geo.mps", 4000);
    ChunkedMesh cm = ChunkedMesh::open(store, 4 << 20);
    ASSERT_GT(cm.n_chunks(), 10u);
    SimplifyOptions o;
    o.ratio = 0.1;
    simplify(cm, nullptr, o);
    EXPECT_NEAR(double(cm.n_faces()), 6945.0, 69.5);
    bool doubles = true;
    cm.for_each_chunk([&](const Chunk& ch) {
      if (ch.mesh.precision() != Precision::Float64) doubles = false;
    });
    EXPECT_TRUE(doubles);
    cm.commit();
    const std::string out = tmp("geo_out.ply");
    export_store(store, out);
    const HalfedgeMesh back = load_mesh(out).mesh;
    EXPECT_EQ(back.precision(), Precision::Float64);
    EXPECT_EQ(back.n_faces(), cm.n_faces());
    // no cracks between chunks: no more border than the bunny's own holes had (223 edges)
    EXPECT_LE(boundary_edges(back), 223u);
    CompareOptions co;
    co.samples = 300000;
    const CompareResult r =
        compare_meshes(ChunkedMesh::from_mesh(m), ChunkedMesh::from_mesh(back), co);
    err[geo] = r.symmetric.max / r.diagonal;
    mean[geo] = r.symmetric.mean / r.diagonal;
    fs::remove_all(store);
    fs::remove(in);
    fs::remove(out);
  }
  // (before: 0.91% / 0.038% of the diagonal in UTM coordinates, 0.26% / 0.015% at the origin)
  EXPECT_LT(mean[1], 1.2 * mean[0]) << mean[1] << " vs " << mean[0];
  EXPECT_LT(err[1], 1.5 * err[0]) << err[1] << " vs " << err[0];
}

TEST(Simplify, LockedBoundaryKeepsEveryLoopAndVertex) {
  if (!fs::exists(bunny())) GTEST_SKIP();
  HalfedgeMesh m = load_mesh(bunny()).mesh;
  std::set<std::array<double, 3>> rim;
  for (Vertex v : m.vertices())
    if (m.is_boundary(v) && !m.is_isolated(v))
      rim.insert({m.position(v).x(), m.position(v).y(), m.position(v).z()});
  SimplifyOptions o;
  o.ratio = 0.1;
  o.lock_boundary = true;
  simplify(m, nullptr, o);
  EXPECT_EQ(boundary_edges(m), 223u);
  EXPECT_EQ(boundary_loops(m), 5u);
  auto after = positions(m);
  for (auto& p : rim) ASSERT_TRUE(after.count(p));
  EXPECT_NEAR(double(m.n_faces()), 6945.0, 70.0);
  EXPECT_TRUE(m.check_topology().ok());
}

TEST(Simplify, GuardsAreRespected) {
  HalfedgeMesh base = grid(40);
  for (Vertex v : base.vertices()) {
    Vec3 p = base.position(v);
    p.z() = 0.2 * std::sin(7 * p.x()) * std::sin(4 * p.y());
    base.position(v) = p;
  }
  {
    HalfedgeMesh m = base;
    SimplifyOptions o;
    o.ratio = 0.05;
    o.max_valence = 7;
    simplify(m, nullptr, o);
    for (Vertex v : m.vertices()) ASSERT_LE(m.valence(v), 7u);
  }
  {
    HalfedgeMesh m = base;
    SimplifyOptions o;
    o.ratio = 0.05;
    o.edge_length = 0.2;
    simplify(m, nullptr, o);
    for (Edge e : m.edges()) {
      const Halfedge h = m.halfedge(e, 0);
      ASSERT_LE((m.position(m.to_vertex(h)) - m.position(m.from_vertex(h))).norm(), 0.2 + 1e-12);
    }
  }
  {
    HalfedgeMesh m = base;
    SimplifyOptions o;
    o.ratio = 0.05;
    o.hausdorff_error = 0.002;
    simplify(m, nullptr, o);
    // every original vertex within the limit of the result
    ChunkedMesh a = ChunkedMesh::from_mesh(base), b = ChunkedMesh::from_mesh(m);
    CompareOptions co;
    co.samples = 1;  // the vertices (always sampled) are what the guard bounds
    CompareResult r = compare_meshes(a, b, co);
    EXPECT_LE(r.a_to_b.max, 0.002 * (1 + 1e-9));
    EXPECT_GT(m.n_faces(), 3200u * 0.05);  // the guard stopped it early
  }
  {
    HalfedgeMesh m = base, free = base;
    SimplifyOptions o;
    o.ratio = 0.02;
    o.normal_deviation = 5;
    simplify(m, nullptr, o);
    SimplifyOptions f;
    f.ratio = 0.02;
    simplify(free, nullptr, f);
    EXPECT_GT(m.n_faces(), free.n_faces());
    EXPECT_TRUE(m.check_topology().ok());
  }
}

TEST(Simplify, AStoreOfManyChunksMeetsTheTargetWithEitherCost) {
  // more chunks than the curves are recorded for (a sample of them sets the first pass's
  // budget), the rest merged into one chunk for the last pass: the target within 1%
  SynthOptions so;
  so.faces = 200000;
  so.seed = 9;
  const std::string ply = tmp("many.ply");
  {
    PlyWriter w(ply);
    synthesize_scan(w, so);
  }
  for (SimplifyCost cost : {SimplifyCost::kVolume, SimplifyCost::kQuadric})
    for (double ratio : {0.3, 0.01}) {  // (0.3: three times the goal does not fit as one chunk,
                                        // so the first pass aims at the goal itself)
      const std::string store = import_store(ply, "many.mps", 2000);
      ChunkedMesh cm = ChunkedMesh::open(store, 48 << 20);  // (not all of it as one chunk)
      ASSERT_GT(cm.n_chunks(), 64u);
      SimplifyOptions o;
      o.ratio = ratio;
      o.cost = cost;
      const SimplifyResult r = simplify(cm, nullptr, o);
      EXPECT_NEAR(double(cm.n_faces()), ratio * r.faces_before, 0.01 * ratio * r.faces_before)
          << (cost == SimplifyCost::kVolume ? "volume" : "quadric") << " " << ratio;
      EXPECT_GE(r.passes.size(), 2u);
      cm.for_each_chunk([](const Chunk& c) { ASSERT_TRUE(c.mesh.check_topology().ok()); });
      fs::remove_all(store);
    }
  fs::remove(ply);
}

TEST(Simplify, AVertexTargetCountsEveryVertexAndIsMet) {
  // a scan with holes, whose vertices inside the holes stay unreferenced (as in real scans):
  // n_vertices counts them (they are kept), in memory exactly, on a store within 1%
  const HalfedgeMesh scan = synth_scan(60000, 4, false);
  auto unreferenced = [](const HalfedgeMesh& m) {
    uint64_t n = 0;
    for (Vertex v : m.vertices()) n += m.is_isolated(v);
    return n;
  };
  const uint64_t stray = unreferenced(scan);
  ASSERT_GT(stray, 100u);
  for (bool lock : {false, true}) {
    HalfedgeMesh m = scan;
    SimplifyOptions o;
    o.keep_unreferenced = true;  // (what this test is about keeps them)
    o.n_vertices = 3000;
    o.lock_boundary = lock;
    const SimplifyResult r = simplify(m, nullptr, o);
    EXPECT_EQ(m.n_vertices(), 3000u) << lock;
    EXPECT_EQ(r.vertices_after, 3000u);
    EXPECT_EQ(r.target_vertices, 3000u);
    EXPECT_EQ(r.target_faces, 0u);
    EXPECT_TRUE(r.target_met());
    EXPECT_EQ(unreferenced(m), stray);
    EXPECT_TRUE(m.check_topology().ok());
  }
  {  // fewer than the stray points: refused, the mesh unchanged
    HalfedgeMesh m = scan;
    SimplifyOptions o;
    o.keep_unreferenced = true;  // (what this test is about keeps them)
    o.n_vertices = stray;
    EXPECT_THROW(simplify(m, nullptr, o), InvalidArgument);
    EXPECT_EQ(m.n_faces(), scan.n_faces());
  }
  const std::string ply = tmp("vtarget.ply");
  save_mesh(scan, ply);
  for (uint64_t target : {uint64_t(3000), uint64_t(12000)}) {
    const std::string store = import_store(ply, "vtarget.mps", 1500);
    ChunkedMesh cm = ChunkedMesh::open(store, 4 << 20);  // (not all of it as one chunk)
    ASSERT_GT(cm.n_chunks(), 16u);
    SimplifyOptions o;
    o.keep_unreferenced = true;  // (what this test is about keeps them)
    o.n_vertices = target;
    const SimplifyResult r = simplify(cm, nullptr, o);
    EXPECT_NEAR(double(cm.n_vertices()), double(target), 0.01 * target) << target;
    EXPECT_TRUE(r.target_met()) << target;
    EXPECT_EQ(r.vertices_after, cm.n_vertices());
    cm.for_each_chunk([](const Chunk& c) { ASSERT_TRUE(c.mesh.check_topology().ok()); });
    fs::remove_all(store);
  }
  fs::remove(ply);
}

TEST(Simplify, ClosedStaysClosedInMemoryAndInChunks) {
  SynthOptions so;
  so.faces = 40000;
  so.holes = 0;
  so.closed = true;
  so.seed = 5;
  const std::string ply = tmp("closed.ply");
  {
    PlyWriter w(ply);
    synthesize_scan(w, so);
  }
  HalfedgeMesh m = load_mesh(ply).mesh;
  ASSERT_EQ(boundary_edges(m), 0u);
  SimplifyOptions o;
  o.ratio = 0.05;
  simplify(m, nullptr, o);
  EXPECT_EQ(boundary_edges(m), 0u);
  EXPECT_TRUE(m.check_topology().ok());
  const std::string store = import_store(ply, "closed.mps", 1500);
  {
    ChunkedMesh cm = ChunkedMesh::open(store, 2 << 20);
    ASSERT_GT(cm.n_chunks(), 16u);
    SimplifyResult r = simplify(cm, nullptr, o);
    EXPECT_GE(r.passes.size(), 2u);
    EXPECT_EQ(cm.n_boundary_edges(), 0u);
    EXPECT_NEAR(double(cm.n_faces()), 0.05 * r.faces_before, 0.01 * 0.05 * r.faces_before);
    cm.for_each_chunk([](const Chunk& c) { ASSERT_TRUE(c.mesh.check_topology().ok()); });
    cm.commit();
  }
  EXPECT_TRUE(verify_store(store).ok());
  fs::remove_all(store);
  fs::remove(ply);
}

TEST(Simplify, BunnyInChunksMeetsTheTargetNearTheInMemoryError) {
  if (!fs::exists(bunny())) GTEST_SKIP();
  ChunkedMesh original = ChunkedMesh::load(bunny());
  SimplifyOptions o;
  o.ratio = 0.1;
  const HalfedgeMesh mem = simplified_bunny(o);
  const std::string store = import_store(bunny(), "bunny.mps", 600);
  ChunkedMesh cm = ChunkedMesh::open(store, 3 << 19);
  ASSERT_GT(cm.n_chunks(), 100u);
  SimplifyResult r = simplify(cm, nullptr, o);
  EXPECT_NEAR(double(cm.n_faces()), 6945.0, 69.5);
  CompareOptions co;
  co.samples = 300000;
  ChunkedMesh inmem = ChunkedMesh::from_mesh(mem);
  CompareResult em = compare_meshes(original, inmem, co);
  CompareResult ec = compare_meshes(original, cm, co);
  // measured: max 0.320% vs 0.217%, mean 0.0229% vs 0.0139% (chunks of 600 faces, a 1.5 MiB
  // cache: seven passes, each fitted to the pass before)
  EXPECT_LT(ec.symmetric.max, 2.0 * em.symmetric.max) << to_text(ec) << to_text(em);
  EXPECT_LT(ec.symmetric.mean, 1.8 * em.symmetric.mean) << to_text(ec) << to_text(em);
  EXPECT_LT(em.symmetric.max, 0.003 * em.diagonal);  // 0.3% of the diagonal
  fs::remove_all(store);
}

TEST(Simplify, FittingLowersTheMeanDistanceOnTheBunny) {
  if (!fs::exists(bunny())) GTEST_SKIP();
  ChunkedMesh original = ChunkedMesh::load(bunny());
  CompareOptions co;
  co.samples = 300000;
  CompareResult e[2];
  for (unsigned fit : {0u, 2u}) {
    SimplifyOptions o;
    o.ratio = 0.1;
    o.cost = SimplifyCost::kQuadric;
    o.fit_iterations = fit;
    const HalfedgeMesh m = simplified_bunny(o);
    EXPECT_NEAR(double(m.n_faces()), 6945.0, 70.0);
    EXPECT_TRUE(m.check_topology().ok());
    e[fit ? 1 : 0] = compare_meshes(original, ChunkedMesh::from_mesh(m), co);
  }
  // measured: mean 0.0192% -> 0.0159% of the diagonal, max 0.205% -> 0.214% (climbed to)
  EXPECT_LT(e[1].symmetric.mean, 0.9 * e[0].symmetric.mean) << to_text(e[1]) << to_text(e[0]);
  EXPECT_LT(e[1].symmetric.max, 1.1 * e[0].symmetric.max) << to_text(e[1]) << to_text(e[0]);
  EXPECT_LT(e[1].symmetric.max, 0.0022 * e[1].diagonal);    // (the goal 0.21%: not met)
  EXPECT_LT(e[1].symmetric.mean, 0.00017 * e[1].diagonal);  // 0.017%
}

TEST(Simplify, TheVolumeCostLowersTheMeanDistanceOnTheBunny) {
  if (!fs::exists(bunny())) GTEST_SKIP();
  ChunkedMesh original = ChunkedMesh::load(bunny());
  CompareOptions co;
  co.samples = 300000;
  CompareResult e[2];
  for (SimplifyCost cost : {SimplifyCost::kQuadric, SimplifyCost::kVolume}) {
    SimplifyOptions o;
    o.ratio = 0.1;
    o.cost = cost;
    SimplifyResult r;
    const HalfedgeMesh m = simplified_bunny(o, &r);
    EXPECT_NEAR(double(m.n_faces()), 6945.0, 70.0);
    EXPECT_TRUE(m.check_topology().ok());
    EXPECT_GT(boundary_edges(m), 0u);  // the holes stay open
    EXPECT_GT(r.max_error, 0.0);
    e[cost == SimplifyCost::kVolume] = compare_meshes(original, ChunkedMesh::from_mesh(m), co);
  }
  // measured: mean 0.0159% -> 0.0138% of the diagonal, max 0.214% -> 0.217% (climbed to;
  // 0.240% without the fitting's pull of each vertex towards the input's tangent plane)
  EXPECT_LT(e[1].symmetric.mean, 0.92 * e[0].symmetric.mean) << to_text(e[1]) << to_text(e[0]);
  EXPECT_LT(e[1].symmetric.mean, 0.00014 * e[1].diagonal);  // the goal: 0.014%
  EXPECT_LT(e[1].symmetric.max, 0.0023 * e[1].diagonal);    // (the goal 0.21%: not met)
}

TEST(Simplify, TheVolumeCostKeepsAnOpenBorderAndAClosedSurface) {
  // a noisy open sheet (its border jagged) and a closed surface: no crack, the border kept,
  // the mean distance below the quadric cost's and the largest near it
  for (bool open : {true, false}) {
    SynthOptions so;
    so.faces = 40000;
    so.closed = !open;
    so.holes = 0;
    so.seed = 3;
    HalfedgeMesh before;
    MeshBuilder b(before);
    synthesize_scan(b, so);
    const ChunkedMesh view = ChunkedMesh::from_mesh(before);
    const size_t border = boundary_edges(before);
    CompareResult e[2];
    for (SimplifyCost cost : {SimplifyCost::kQuadric, SimplifyCost::kVolume}) {
      HalfedgeMesh m = before;
      SimplifyOptions o;
      o.ratio = 0.05;
      o.cost = cost;
      simplify(m, nullptr, o);
      EXPECT_TRUE(m.check_topology().ok());
      EXPECT_NEAR(double(m.n_faces()), 0.05 * double(before.n_faces()),
                  0.01 * 0.05 * double(before.n_faces()));
      if (open) {
        EXPECT_GT(boundary_edges(m), 0u);
        EXPECT_LE(boundary_edges(m), border);
      } else {
        EXPECT_EQ(boundary_edges(m), 0u);
      }
      CompareOptions co;
      co.samples = 200000;
      e[cost == SimplifyCost::kVolume] = compare_meshes(view, ChunkedMesh::from_mesh(m), co);
    }
    // measured (open / closed): mean 0.0774 -> 0.0711% / 0.0348 -> 0.0306%, max 0.829 ->
    // 0.965% / 0.294 -> 0.277%
    EXPECT_LT(e[1].symmetric.mean, 0.95 * e[0].symmetric.mean) << to_text(e[1]) << to_text(e[0]);
    EXPECT_LT(e[1].symmetric.max, 1.3 * e[0].symmetric.max) << to_text(e[1]) << to_text(e[0]);
  }
}

/// Edges used by one face only, of the faces of `chunks` welded by global id.
size_t open_edges(const std::vector<const Chunk*>& chunks) {
  std::map<std::pair<uint64_t, uint64_t>, int> uses;
  for (const Chunk* c : chunks)
    for (Face f : c->mesh.faces()) {
      std::vector<uint64_t> g;
      for (Vertex v : c->mesh.vertices(f)) g.push_back(c->global_ids[v.idx()]);
      for (size_t i = 0; i < g.size(); ++i) {
        const uint64_t a = g[i], b = g[(i + 1) % g.size()];
        ++uses[{std::min(a, b), std::max(a, b)}];
      }
    }
  size_t n = 0;
  for (const auto& [e, k] : uses) n += k == 1;
  return n;
}

TEST(Simplify, RegroupingMergesChunksUpToTheLargestStartingChunk) {
  // a store of many small chunks simplified to 4%: after the first pass the chunks are a few
  // percent of their size, so a regrouping merges as many neighbours as the largest starting
  // chunk holds (not only pairs: each pass would then halve the chunks alone); each group is
  // read from the levels kept (a chunk's children are what was merged into it)
  const std::string store = closed_scan_store(60000, 7, "groups", 1000);
  SimplifyOptions o;
  o.ratio = 0.04;
  o.keep_levels = true;
  ChunkedMesh cm = ChunkedMesh::open(store, 6 << 20);
  ASSERT_GE(cm.n_chunks(), 48u);
  uint64_t cap = 0;
  for (const ChunkInfo& c : cm.manifest()->chunks) cap = std::max(cap, c.faces);
  const SimplifyResult r = simplify(cm, nullptr, o);
  ASSERT_GE(r.passes.size(), 2u);
  EXPECT_LT(r.passes[1].chunks, r.passes[0].chunks / 2) << "only pairs merged";
  const std::vector<LodLevel>& lod = cm.manifest()->lod;
  ASSERT_EQ(lod.size(), r.passes.size() + 1);
  // (a mesh that fits the budget as a whole becomes one chunk, whatever it holds)
  for (size_t k = 1; k + 1 < lod.size() && lod[k + 1].chunks.size() > 1; ++k) {
    std::vector<uint64_t> group(lod[k + 1].chunks.size(), 0);
    std::vector<int> children(group.size(), 0);
    for (size_t c = 0; c < lod[k].chunks.size(); ++c) {
      group[lod[k].parent[c]] += lod[k].chunks[c].faces;
      ++children[lod[k].parent[c]];
    }
    for (size_t g = 0; g < group.size(); ++g)
      if (children[g] > 2) {
        EXPECT_LE(group[g], cap) << "level " << k + 1 << " chunk " << g;
      }
  }
  EXPECT_LE(double(cm.n_faces()), 1.01 * double(r.target_faces));
  cm.for_each_chunk([](const Chunk& ch) { EXPECT_TRUE(ch.mesh.check_topology().ok()); });
}

TEST(Simplify, EachPassLeasesItsThreadsWorkingSetsFromTheMeshBudget) {
  // 60 chunks to 60% under a budget the result cannot fit as one chunk: pairs still merge
  // after pass 1, into chunks larger than any at the start. Each pass's threads lease
  // kChunkWorkBytesPerFace per face of the largest chunk they run on from the mesh's budget,
  // the cache shrinking to make room (the cache and the leases within the budget), and all of
  // it is given back at the end.
  const std::string store = closed_scan_store(60000, 11, "grow", 1000);
  SimplifyOptions o;
  o.ratio = 0.6;
  o.keep_levels = true;
  const uint64_t B = 6 << 20;
  ChunkedMesh cm = ChunkedMesh::open(store, B);
  MemoryBudget& mb = cm.memory_budget();
  ASSERT_EQ(mb.total(), B);
  uint64_t cap = 0;
  for (const ChunkInfo& c : cm.manifest()->chunks) cap = std::max(cap, c.faces);
  std::mutex mu;
  std::set<uint64_t> chunk_leases;
  int calls = 0;
  o.progress = [&](double) {
    std::lock_guard<std::mutex> l(mu);
    uint64_t work = 0;
    for (const auto& [name, bytes] : mb.leases()) {
      work += bytes;
      if (name == "chunks") chunk_leases.insert(bytes);
    }
    EXPECT_EQ(cm.cache()->budget(), mb.elastic_share());
    EXPECT_LE(cm.cache()->budget() + work, B);
    ++calls;
    return true;
  };
  const SimplifyResult r = simplify(cm, nullptr, o);
  EXPECT_GT(calls, 0);
  EXPECT_TRUE(mb.leases().empty());
  EXPECT_EQ(cm.cache()->budget(), uint64_t(double(B) * MemoryBudget::kCacheCeiling));
  ASSERT_GE(r.passes.size(), 2u);
  const std::vector<LodLevel>& lod = cm.manifest()->lod;
  ASSERT_EQ(lod.size(), r.passes.size() + 1);
  uint64_t merged = 0;                            // the largest chunk a pass after the first ran on
  for (size_t k = 1; k < r.passes.size(); ++k) {  // pass k + 1 runs on level k's groups
    std::vector<uint64_t> group(lod[k + 1].chunks.size(), 0);
    for (size_t c = 0; c < lod[k].chunks.size(); ++c)
      group[lod[k].parent[c]] += lod[k].chunks[c].faces;
    merged = std::max(merged, *std::max_element(group.begin(), group.end()));
  }
  EXPECT_GT(merged, cap) << "no pass had chunks larger than at the start";
  bool found = false;  // that pass's lease: some threads' working sets for that chunk size
  for (uint64_t bytes : chunk_leases)
    for (uint64_t t = 1; t <= 64; ++t) found |= bytes == t * merged * kChunkWorkBytesPerFace;
  EXPECT_TRUE(found);
  EXPECT_LE(std::abs(double(cm.n_faces()) - double(r.target_faces)), 0.01 * r.target_faces);
  cm.for_each_chunk([](const Chunk& ch) { EXPECT_TRUE(ch.mesh.check_topology().ok()); });
}

TEST(Simplify, KeptLevelsOfDetailFormAHierarchyWithoutCracks) {
  // a closed scan in 30 chunks, simplified to 5% under a budget that takes several passes,
  // keeping the levels: the input, each pass, the result; every level closed, and a cut that
  // takes one chunk's children from a finer level and the rest from the coarser one closed too
  const HalfedgeMesh m = closed_scan(60000, 5);
  const std::string ply = tmp("levels.ply");
  save_mesh(m, ply);
  const std::string store = import_store(ply, "levels.mps", 2000);
  SimplifyOptions o;
  o.ratio = 0.05;
  o.keep_levels = true;
  uint64_t faces_after = 0;
  size_t passes = 0;
  {
    ChunkedMesh cm = ChunkedMesh::open(store, 8 << 20);
    ASSERT_GT(cm.n_chunks(), 20u);
    const uint64_t faces_before = cm.n_faces();
    const SimplifyResult r = simplify(cm, nullptr, o);
    passes = r.passes.size();
    ASSERT_GE(passes, 2u);
    faces_after = cm.n_faces();
    const std::vector<LodLevel>& lod = cm.manifest()->lod;
    ASSERT_EQ(lod.size(), passes + 1);
    EXPECT_EQ(lod.front().faces, faces_before);
    EXPECT_EQ(lod.front().error, 0.0);
    EXPECT_EQ(lod.back().faces, faces_after);
    EXPECT_EQ(lod.back().chunks.size(), cm.n_chunks());
    EXPECT_TRUE(lod.back().parent.empty());
    for (size_t k = 0; k + 1 < lod.size(); ++k) {
      SCOPED_TRACE("level " + std::to_string(k));
      EXPECT_LE(lod[k + 1].faces, lod[k].faces);
      EXPECT_GE(lod[k + 1].error, lod[k].error);
      EXPECT_EQ(lod[k + 1].faces, r.passes[k].faces_after);
      ASSERT_EQ(lod[k].parent.size(), lod[k].chunks.size());
      std::vector<int> children(lod[k + 1].chunks.size(), 0);
      for (uint32_t p : lod[k].parent) ++children.at(p);
      for (int c : children) EXPECT_GE(c, 1);
      // a chunk's error is at least its children's, and some chunk's is the level's
      ASSERT_EQ(lod[k + 1].chunk_error.size(), lod[k + 1].chunks.size());
      for (size_t c = 0; c < lod[k].parent.size(); ++c)
        EXPECT_GE(lod[k + 1].chunk_error[lod[k].parent[c]], lod[k].chunk_error[c]);
      EXPECT_EQ(*std::max_element(lod[k + 1].chunk_error.begin(), lod[k + 1].chunk_error.end()),
                lod[k + 1].error);
    }
    EXPECT_EQ(lod.back().error, r.max_error);
    for (double e : lod.front().chunk_error) EXPECT_EQ(e, 0.0);
    // every level from its own files: valid chunks, its face count, closed; the mixed cuts
    std::vector<std::vector<Chunk>> levels(lod.size());
    for (uint32_t k = 0; k < lod.size(); ++k) {
      uint64_t faces = 0;
      std::vector<const Chunk*> all;
      for (uint32_t i = 0; i < lod[k].chunks.size(); ++i)
        levels[k].push_back(cm.read_lod_chunk(k, i));
      for (const Chunk& c : levels[k]) {
        EXPECT_TRUE(c.mesh.check_topology().ok());
        faces += c.mesh.n_faces();
        all.push_back(&c);
      }
      EXPECT_EQ(faces, lod[k].faces) << k;
      EXPECT_EQ(open_edges(all), 0u) << "level " << k;
    }
    for (uint32_t k = 0; k + 1 < lod.size(); ++k)
      for (uint32_t g = 0; g < lod[k + 1].chunks.size(); ++g) {
        std::vector<const Chunk*> cut;
        for (uint32_t i = 0; i < lod[k].chunks.size(); ++i)
          if (lod[k].parent[i] == g) cut.push_back(&levels[k][i]);
        for (uint32_t j = 0; j < lod[k + 1].chunks.size(); ++j)
          if (j != g) cut.push_back(&levels[k + 1][j]);
        EXPECT_EQ(open_edges(cut), 0u)
            << "chunk " << g << " of level " << k + 1 << " replaced by its children";
      }
    {  // (the check sees a hole: a chunk's children without one of them)
      std::vector<const Chunk*> cut;
      const uint32_t k = 0, g = lod[0].parent[0];
      bool skipped = false;
      for (uint32_t i = 0; i < lod[k].chunks.size(); ++i)
        if (lod[k].parent[i] == g) {
          if (skipped) cut.push_back(&levels[k][i]);
          skipped = true;
        }
      for (uint32_t j = 0; j < lod[k + 1].chunks.size(); ++j)
        if (j != g) cut.push_back(&levels[k + 1][j]);
      EXPECT_GT(open_edges(cut), 0u);
    }
    EXPECT_THROW(cm.read_lod_chunk(uint32_t(lod.size()), 0), InvalidArgument);
    cm.commit();
  }
  {  // committed: the levels survive reopening and garbage collection
    Store st = Store::open(store);
    st.collect_garbage();
    ASSERT_EQ(st.manifest().lod.size(), passes + 1);
    for (uint32_t k = 0; k < st.manifest().lod.size(); ++k)
      for (uint32_t i = 0; i < st.manifest().lod[k].chunks.size(); ++i)
        EXPECT_NO_THROW(st.read_level_chunk(k, i));
  }
  EXPECT_TRUE(verify_store(store).ok());
  {  // a flipped byte in a level's file is found and named
    const std::string f = store + "/" + Store::open(store).manifest().lod[0].chunks[0].file;
    auto flip = [&] {  // (byte 100 of the file, bit 5; twice puts it back)
      std::fstream io(f, std::ios::in | std::ios::out | std::ios::binary);
      io.seekg(100);
      char ch = 0;
      io.read(&ch, 1);
      ch = char(ch ^ 0x20);
      io.seekp(100);
      io.write(&ch, 1);
    };
    flip();
    const VerifyReport v = verify_store(store);
    ASSERT_EQ(v.problems.size(), 1u);
    EXPECT_NE(v.problems[0].find("level of detail 0 chunk 0: size or checksum"), std::string::npos)
        << v.problems[0];
    flip();
  }
  EXPECT_TRUE(verify_store(store).ok());
  {  // a run with keep_levels replaces them; one without drops them (they led to the chunks
     // it replaces)
    ChunkedMesh cm = ChunkedMesh::open(store, 8 << 20);
    o.ratio = 0.5;
    simplify(cm, nullptr, o);
    ASSERT_GE(cm.manifest()->lod.size(), 2u);
    EXPECT_EQ(cm.manifest()->lod.front().faces, faces_after);
    EXPECT_EQ(cm.manifest()->lod.back().faces, cm.n_faces());
    o.keep_levels = false;
    simplify(cm, nullptr, o);
    EXPECT_TRUE(cm.manifest()->lod.empty());
    o.keep_levels = true;
  }
  {  // a cancelled run keeps no levels (the last would not be the chunks)
    import_store(ply, "levels.mps", 2000);
    ChunkedMesh cm = ChunkedMesh::open(store, 8 << 20);
    o.ratio = 0.05;
    int calls = 0;
    o.progress = [&](double) { return ++calls < 3; };
    EXPECT_THROW(simplify(cm, nullptr, o), Cancelled);
    EXPECT_TRUE(cm.manifest()->lod.empty());
    o.progress = {};
  }
  // in memory there is no store to keep levels in
  HalfedgeMesh copy = m;
  EXPECT_THROW(simplify(copy, nullptr, o), InvalidArgument);
  ChunkedMesh in_memory = ChunkedMesh::from_mesh(m);
  EXPECT_THROW(simplify(in_memory, nullptr, o), InvalidArgument);
  EXPECT_EQ(in_memory.n_faces(), m.n_faces());
  fs::remove_all(store);
  fs::remove(ply);
}

TEST(Simplify, AStoreThatFitsTheBudgetIsSimplifiedAsOneChunk) {
  if (!fs::exists(bunny())) GTEST_SKIP();
  ChunkedMesh original = ChunkedMesh::load(bunny());
  SimplifyOptions o;
  o.ratio = 0.1;
  const HalfedgeMesh mem = simplified_bunny(o);
  const std::string store = import_store(bunny(), "bunny_fits.mps", 4000);
  {
    ChunkedMesh cm = ChunkedMesh::open(store, 256 << 20);
    ASSERT_GT(cm.n_chunks(), 10u);
    SimplifyResult r = simplify(cm, nullptr, o);
    ASSERT_EQ(r.passes.size(), 1u);
    EXPECT_EQ(r.passes[0].chunks, 1u);
    EXPECT_EQ(cm.n_chunks(), 1u);
    EXPECT_NEAR(double(cm.n_faces()), double(mem.n_faces()), 2.0);
    CompareOptions co;
    co.samples = 200000;
    CompareResult em = compare_meshes(original, ChunkedMesh::from_mesh(mem), co);
    CompareResult ec = compare_meshes(original, cm, co);
    // the in-memory quality (the vertices come in another order: ties break differently)
    EXPECT_LT(ec.symmetric.max, 1.05 * em.symmetric.max) << to_text(ec) << to_text(em);
    EXPECT_LT(ec.symmetric.mean, 1.05 * em.symmetric.mean) << to_text(ec) << to_text(em);
    cm.for_each_chunk([](const Chunk& c) { ASSERT_TRUE(c.mesh.check_topology().ok()); });
    cm.commit();
  }
  EXPECT_TRUE(verify_store(store).ok());
  {  // again, with a selection and lock_boundary: locked vertices stay bit for bit
    ChunkedMesh cm = ChunkedMesh::open(store, 256 << 20);
    const uint64_t rim = cm.n_boundary_edges();
    Selection movable = select_by_expr(cm, ElementKind::Vertex, [&](Handle h) {
      const Vec3 p = cm.position(Vertex(h.id()));
      return int(std::floor(p.x() * 1000)) % 3 != 0;
    });
    std::set<std::array<double, 3>> locked;
    cm.for_each_chunk([&](const Chunk& c) {
      const std::vector<uint8_t> mk = movable.bits().to_mask(c.id);
      for (Vertex v : c.mesh.vertices())
        if (!mk[v.idx()] && !c.mesh.is_isolated(v)) {
          const Vec3& p = c.mesh.position(v);
          locked.insert({p.x(), p.y(), p.z()});
        }
    });
    SimplifyOptions lo = o;
    lo.lock_boundary = true;
    SimplifyResult r = simplify(cm, &movable, lo);
    EXPECT_EQ(r.passes.size(), 1u);
    std::set<std::array<double, 3>> after;
    cm.for_each_chunk([&](const Chunk& c) {
      for (Vertex v : c.mesh.vertices())
        after.insert({c.mesh.position(v).x(), c.mesh.position(v).y(), c.mesh.position(v).z()});
      EXPECT_FALSE(c.mesh.get_vertex_property<int>("meshpipe:simplify_locked"));
    });
    for (auto& p : locked) ASSERT_TRUE(after.count(p)) << "a locked vertex moved or went";
    EXPECT_EQ(cm.n_boundary_edges(), rim);  // every rim edge kept
    EXPECT_LT(r.faces_after, r.faces_before);
  }
  fs::remove_all(store);
}

TEST(Simplify, LargeMeshesRunInParallelPartsStayClosedAndDoNotDependOnThreads) {
  // batched passes in spatial parts (above 50k vertices)
  const HalfedgeMesh original = closed_scan(260000, 9);
  for (double ratio : {0.05, 0.3}) {
    HalfedgeMesh m = original;
    SimplifyOptions o;
    o.ratio = ratio;
    SimplifyResult r = simplify(m, nullptr, o);
    EXPECT_NEAR(double(m.n_faces()), ratio * r.faces_before, 0.01 * ratio * r.faces_before);
    EXPECT_EQ(boundary_edges(m), 0u);
    EXPECT_TRUE(m.check_topology().ok());
    CompareOptions co;
    co.samples = 200000;
    CompareResult c =
        compare_meshes(ChunkedMesh::from_mesh(original), ChunkedMesh::from_mesh(m), co);
    EXPECT_LT(c.symmetric.max, 0.01 * c.diagonal) << to_text(c);
    // one thread: the same mesh, bit for bit
    HalfedgeMesh one = original;
    {
      tbb::global_control gc(tbb::global_control::max_allowed_parallelism, 1);
      simplify(one, nullptr, o);
    }
    ASSERT_EQ(one.n_faces(), m.n_faces());
    ASSERT_EQ(one.vertices_size(), m.vertices_size());
    for (Vertex v : m.vertices()) ASSERT_EQ(one.position(v), m.position(v));
    for (Face f : m.faces()) {
      std::vector<uint32_t> a, b;
      for (Vertex v : m.vertices(f)) a.push_back(v.idx());
      for (Vertex v : one.vertices(f)) b.push_back(v.idx());
      ASSERT_EQ(a, b);
    }
  }
}

TEST(Simplify, LargeMeshesKeepLocksAndGuardsInParallelParts) {
  HalfedgeMesh base = grid(250);  // 63k vertices, 125k faces: batched, in parts
  for (Vertex v : base.vertices()) {
    Vec3 p = base.position(v);
    p.z() = 0.1 * std::sin(9 * p.x()) * std::cos(7 * p.y());
    base.position(v) = p;
  }
  {
    HalfedgeMesh m = base;
    std::set<std::array<double, 3>> locked;
    const std::vector<uint8_t> movable = random_locks(m, 11, 4, locked);
    SimplifyOptions o;
    o.ratio = 0.2;
    SimplifyResult r = simplify(m, &movable, o);
    EXPECT_GT(r.collapses, 20000u);
    auto after = positions(m);
    for (auto& p : locked) ASSERT_TRUE(after.count(p)) << "a locked vertex moved or went";
    EXPECT_TRUE(m.check_topology().ok());
  }
  {
    HalfedgeMesh m = base;
    SimplifyOptions o;
    o.ratio = 0.02;
    o.max_valence = 7;
    o.edge_length = 0.1;
    o.aspect_ratio = 8;
    simplify(m, nullptr, o);
    EXPECT_TRUE(m.check_topology().ok());
    for (Vertex v : m.vertices()) ASSERT_LE(m.valence(v), 7u);
    for (Edge e : m.edges()) {
      const Halfedge h = m.halfedge(e, 0);
      ASSERT_LE((m.position(m.to_vertex(h)) - m.position(m.from_vertex(h))).norm(), 0.1 + 1e-12);
    }
  }
  {
    HalfedgeMesh m = base;
    SimplifyOptions o;
    o.ratio = 0.01;
    o.lock_boundary = true;
    simplify(m, nullptr, o);
    EXPECT_EQ(boundary_edges(m), 1000u);  // every rim edge of the 250 x 250 grid
    EXPECT_EQ(boundary_loops(m), 1u);
    EXPECT_TRUE(m.check_topology().ok());
  }
}

// The chunk passes record a deep run's steps for the error curves and redo them up to each
// chunk's stop: all the steps must give the recorded run's mesh bit for bit, a prefix a valid
// mesh at the stop.
// The engine renumbers a mesh whose numbering is far from spatial (for the caches): the same
// result as the spatial numbering's up to the order of ties, every locked vertex kept.
TEST(Simplify, AScatteredNumberingGivesTheSameQualityAndKeepsLocks) {
  const HalfedgeMesh ordered = closed_scan(160000, 13);  // 80k vertices
  const HalfedgeMesh scattered = shuffled_vertices(ordered, 3);
  CompareResult e[2];
  uint64_t faces[2];
  for (int k = 0; k < 2; ++k) {
    HalfedgeMesh m = k == 0 ? ordered : scattered;
    std::set<std::array<double, 3>> locked;
    const std::vector<uint8_t> movable = random_locks(m, 17, 32, locked);
    SimplifyOptions o;
    o.ratio = 0.1;
    const SimplifyResult r = simplify(m, &movable, o);
    faces[k] = m.n_faces();
    EXPECT_LE(faces[k], 0.11 * r.faces_before);  // the locks keep some more
    EXPECT_EQ(boundary_edges(m), 0u);
    EXPECT_TRUE(m.check_topology().ok());
    const auto after = positions(m);
    for (auto& p : locked) ASSERT_TRUE(after.count(p)) << "a locked vertex moved or went";
    CompareOptions co;
    co.samples = 200000;
    e[k] = compare_meshes(ChunkedMesh::from_mesh(k == 0 ? ordered : scattered),
                          ChunkedMesh::from_mesh(m), co);
  }
  EXPECT_NEAR(double(faces[1]), double(faces[0]), 0.01 * faces[0]);
  EXPECT_LT(e[1].symmetric.mean, 1.05 * e[0].symmetric.mean) << to_text(e[1]);
  EXPECT_LT(e[1].symmetric.max, 1.5 * e[0].symmetric.max) << to_text(e[1]);
}

TEST(Simplify, RecordedStepsRedoTheRunExactly) {
  // batched in parts, then the greedy tail; in the input's numbering and (scattered: the
  // engine renumbers it) in a random one
  const HalfedgeMesh ordered = closed_scan(140000, 5);
  for (const HalfedgeMesh& mesh : {ordered, shuffled_vertices(ordered, 8)}) {
    auto triangles = [](const HalfedgeMesh& m) {
      std::vector<std::array<uint32_t, 3>> t;
      for (Face f : m.faces()) {
        std::vector<uint32_t> c;
        for (Vertex v : m.vertices(f)) c.push_back(v.idx());
        if (c.size() == 3) t.push_back({c[0], c[1], c[2]});
      }
      return t;
    };
    const std::vector<std::array<uint32_t, 3>> tris = triangles(mesh);
    ASSERT_EQ(tris.size(), mesh.n_faces());
    const std::vector<uint8_t> locked(mesh.vertices_size(), 0);
    qem::Limits L;
    L.target_faces = tris.size() / 20;
    const auto& pa_src = mesh.positions();
    std::vector<Vec3> pa(pa_src.begin(), pa_src.end());
    auto ta = tris;
    const qem::Output a = qem::simplify(pa, ta, locked, L, true);
    ASSERT_EQ(a.steps.size(), a.collapses);
    ASSERT_LE(a.faces, L.target_faces);
    {  // all the steps: the same mesh
      const auto& pb_src = mesh.positions();
      std::vector<Vec3> pb(pb_src.begin(), pb_src.end());
      auto tb = tris;
      qem::Limits all = L;
      all.target_faces = 0;
      const qem::Output b = qem::replay(pb, tb, locked, all, a.steps);
      EXPECT_EQ(b.collapses, a.collapses);
      EXPECT_EQ(b.faces, a.faces);
      ASSERT_EQ(b.face_alive, a.face_alive);
      ASSERT_EQ(b.vertex_alive, a.vertex_alive);
      for (size_t t = 0; t < tris.size(); ++t) {
        if (a.face_alive[t]) {
          ASSERT_EQ(tb[t], ta[t]) << t;
        }
      }
      for (size_t v = 0; v < pa.size(); ++v) {
        if (a.vertex_alive[v]) {
          ASSERT_EQ(pb[v], pa[v]) << v;
        }
      }
    }
    {  // a prefix, with the fitting: at the stop, a closed valid mesh
      const auto& pc_src = mesh.positions();
      std::vector<Vec3> pc(pc_src.begin(), pc_src.end());
      auto tc = tris;
      qem::Limits part = L;
      part.target_faces = tris.size() / 4;
      part.fit_iterations = 2;
      const qem::Output c = qem::replay(pc, tc, locked, part, a.steps, &mesh.positions());
      EXPECT_LE(c.faces, part.target_faces);
      EXPECT_GE(c.faces + 2, part.target_faces);
      HalfedgeMesh m;
      std::vector<uint32_t> id(pc.size(), ~0u);
      for (size_t v = 0; v < pc.size(); ++v)
        if (c.vertex_alive[v]) id[v] = m.add_vertex(pc[v]).idx();
      std::vector<uint64_t> off{0}, ind;
      for (size_t t = 0; t < tc.size(); ++t)
        if (c.face_alive[t]) {
          for (uint32_t x : tc[t]) {
            ASSERT_NE(id[x], ~0u);
            ind.push_back(id[x]);
          }
          off.push_back(ind.size());
        }
      m.build_from_polygons(off.data(), ind.data(), off.size() - 1);
      EXPECT_EQ(m.n_faces(), c.faces);
      EXPECT_TRUE(m.check_topology().ok());
      EXPECT_EQ(boundary_edges(m), 0u);
    }
    {  // steps of another input are refused
      HalfedgeMesh g = grid(4);
      const auto& pg_src = g.positions();
      std::vector<Vec3> pg(pg_src.begin(), pg_src.end());
      auto tg = triangles(g);
      EXPECT_THROW(qem::replay(pg, tg, std::vector<uint8_t>(pg.size(), 0), qem::Limits{}, a.steps),
                   std::logic_error);
    }
  }
}
