// Simplification keeps every property: vertex, face, edge and per-corner (halfedge) values,
// UV seams consistent on both sides, in memory and on stores; polygon targets count faces as
// they were; vertices no face uses are removed unless kept.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <map>
#include <set>

#include "ooc/chunked_mesh.h"
#include "ooc/export.h"
#include "ooc/io/mesh_io.h"
#include "ops/simplify.h"
#include "ops_test_util.h"

using namespace meshpipe;
namespace fs = std::filesystem;

namespace {

/// An n x n grid of quads on a bumpy surface, split into two UV charts at x = 0.5: a face's
/// corners get uv = (x + 2 * side, y) with side 0 left of the seam and 1 right of it, so the
/// vertices on x = 0.5 carry two UVs. Vertex "x0" and "y0" remember where each vertex was,
/// face "id" its index, edge "ekey" a value of its end vertices.
HalfedgeMesh charted_grid(int n, bool quads) {
  HalfedgeMesh m;
  auto x0 = m.add_vertex_property<float>("x0");
  auto y0 = m.add_vertex_property<float>("y0");
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) {
      const double x = double(i) / n, y = double(j) / n;
      const Vertex v = m.add_vertex(Vec3(x, y, 0.08 * std::sin(7 * x) * std::cos(5 * y)));
      x0[v] = float(x), y0[v] = float(y);
    }
  auto V = [&](int i, int j) { return Vertex(0, uint32_t(j * (n + 1) + i)); };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      if (quads) {
        m.add_quad(V(i, j), V(i + 1, j), V(i + 1, j + 1), V(i, j + 1));
      } else {
        m.add_triangle(V(i, j), V(i + 1, j), V(i + 1, j + 1));
        m.add_triangle(V(i, j), V(i + 1, j + 1), V(i, j + 1));
      }
    }
  auto id = m.add_face_property<int32_t>("id");
  auto uv = m.add_halfedge_property<Vec2>("texcoord");
  for (Face f : m.faces()) {
    id[f] = int32_t(f.idx());
    double cx = 0;
    for (Vertex v : m.vertices(f)) cx += x0[v] / m.valence(f);
    const double side = cx < 0.5 ? 0 : 1;
    for (Halfedge h : m.halfedges(f)) {
      const Vertex v = m.to_vertex(h);
      uv[h] = Vec2(x0[v] + 2 * side, y0[v]);
    }
  }
  auto ekey = m.add_edge_property<int32_t>("ekey");
  for (Edge e : m.edges()) {
    const uint32_t a = m.vertex(e, 0).idx(), b = m.vertex(e, 1).idx();
    ekey[e] = int32_t(std::min(a, b) * 100000 + std::max(a, b));
  }
  return m;
}

/// Checks that `s`, a simplification of `m` (charted_grid), kept every property sensibly.
void expect_properties_kept(const HalfedgeMesh& m, const HalfedgeMesh& s, bool edges) {
  ASSERT_TRUE(s.check_topology().ok());
  auto x0 = s.get_vertex_property<float>("x0");
  auto y0 = s.get_vertex_property<float>("y0");
  auto id = s.get_face_property<int32_t>("id");
  auto uv = s.get_halfedge_property<Vec2>("texcoord");
  ASSERT_TRUE(x0 && y0 && id && uv);
  // vertices: the values of an input vertex
  std::set<std::pair<float, float>> input_xy;
  auto mx = m.get_vertex_property<float>("x0"), my = m.get_vertex_property<float>("y0");
  for (Vertex v : m.vertices()) input_xy.insert({mx[v], my[v]});
  for (Vertex v : s.vertices()) ASSERT_TRUE(input_xy.count({x0[v], y0[v]})) << v;
  // the seam's vertices stay where they were, bit for bit, and keep both UVs
  std::map<std::pair<float, float>, Vec3> seam_at;
  for (Vertex v : m.vertices())
    if (mx[v] == 0.5f) seam_at[{mx[v], my[v]}] = m.position(v);
  size_t seam_seen = 0;
  for (Vertex v : s.vertices()) {
    if (x0[v] != 0.5f) continue;
    ++seam_seen;
    EXPECT_EQ(s.position(v), (seam_at[{x0[v], y0[v]}])) << "a seam vertex moved";
    std::set<double> us;
    for (Halfedge h : s.halfedges(v)) {
      const Halfedge in = s.opposite_halfedge(h);  // pointing to v
      if (s.face(in).is_valid()) us.insert(uv[in].x());
    }
    EXPECT_EQ(us.size(), s.is_boundary(v) && us.size() == 1 ? 1u : 2u) << "seam vertex " << v;
  }
  EXPECT_EQ(seam_seen, seam_at.size()) << "a seam vertex went";
  // corners: the UV of their vertex in one chart; every face in one chart (no face straddles
  // the seam with corners of both charts: nothing tears)
  for (Face f : s.faces()) {
    std::set<int> sides;
    for (Halfedge h : s.halfedges(f)) {
      const Vertex v = s.to_vertex(h);
      const double side = uv[h].x() - x0[v];
      ASSERT_TRUE(side == 0.0 || side == 2.0) << "corner " << h << " uv " << uv[h].transpose();
      ASSERT_EQ(uv[h].y(), double(y0[v]));
      sides.insert(int(side));
    }
    EXPECT_EQ(sides.size(), 1u) << "face " << f << " has corners of both charts";
    ASSERT_GE(id[f], 0);
    ASSERT_LT(size_t(id[f]), m.faces_size());
  }
  if (edges) {
    auto ekey = s.get_edge_property<int32_t>("ekey");
    auto mkey = m.get_edge_property<int32_t>("ekey");
    ASSERT_TRUE(ekey && mkey);
    std::set<int32_t> input_keys;
    for (Edge e : m.edges()) input_keys.insert(mkey[e]);
    size_t inherited = 0, defaults = 0;
    for (Edge e : s.edges()) {
      if (ekey[e] == 0) {
        ++defaults;  // a fanned quad's diagonal
        continue;
      }
      ASSERT_TRUE(input_keys.count(ekey[e])) << "edge " << e << " has a value no edge had";
      ++inherited;
    }
    EXPECT_GT(inherited, defaults);
  }
}

}  // namespace

TEST(SimplifyProperties, EveryKindSurvivesInMemoryWithItsUVSeam) {
  for (bool quads : {false, true}) {
    SCOPED_TRACE(quads ? "quads" : "triangles");
    const HalfedgeMesh m = charted_grid(40, quads);
    HalfedgeMesh s = m;
    auto uv_before = s.get_halfedge_property<Vec2>("texcoord");  // (held across the run)
    SimplifyOptions o;
    o.ratio = 0.1;
    const SimplifyResult r = simplify(s, nullptr, o);
    EXPECT_TRUE(r.target_met()) << r.faces_after << " for " << r.target_faces;
    // a ratio counts the faces as they were: a quad once
    EXPECT_EQ(r.target_faces, uint64_t(std::llround(0.1 * double(m.n_faces()))));
    EXPECT_LE(s.n_faces(), m.n_faces());
    expect_properties_kept(m, s, true);
    // the property object from before the run is the mesh's array still
    ASSERT_TRUE(uv_before.array()->attached());
    EXPECT_EQ(uv_before.array(), s.get_halfedge_property<Vec2>("texcoord").array());
  }
}

TEST(SimplifyProperties, AStoreKeepsTheUVsOfAnObjAndMeetsTheSameTarget) {
  const HalfedgeMesh m = charted_grid(48, true);
  const std::string obj = test::temp_path("simprops", "charted.obj");
  save_mesh(m, obj);  // (vertex, face and edge values do not fit an OBJ: the UVs do)
  const HalfedgeMesh read = load_mesh(obj).mesh;
  ASSERT_TRUE(read.get_halfedge_property<Vec2>("texcoord"));
  HalfedgeMesh mem = read;
  SimplifyOptions o;
  o.ratio = 0.2;
  const SimplifyResult rm = simplify(mem, nullptr, o);
  for (uint64_t budget : {uint64_t(256) << 10, uint64_t(64) << 20}) {  // passes; one chunk
    SCOPED_TRACE(budget);
    const std::string store =
        test::import_test_store(obj, test::temp_path("simprops", "charted.mps"), 300);
    {
      ChunkedMesh cm = ChunkedMesh::open(store, budget);
      ASSERT_GT(cm.n_chunks(), 4u);
      const SimplifyResult r = simplify(cm, nullptr, o);
      EXPECT_EQ(r.target_faces, rm.target_faces);
      EXPECT_NEAR(double(r.faces_after), double(rm.faces_after), 0.02 * double(rm.faces_after));
      cm.commit();
    }
    EXPECT_TRUE(verify_store(store).ok());
    const std::string out = test::temp_path("simprops", "charted_out.obj");
    export_store(store, out);
    const HalfedgeMesh back = load_mesh(out).mesh;
    auto uv = back.get_halfedge_property<Vec2>("texcoord");
    ASSERT_TRUE(uv) << "the texture coordinates were dropped";
    // the seam: positions of x = 0.5 all there, each with its two UVs; faces in one chart
    size_t seam = 0;
    for (Vertex v : back.vertices()) {
      if (back.position(v).x() != 0.5) continue;
      ++seam;
      std::set<double> sides;
      for (Halfedge h : back.halfedges(v)) {
        const Halfedge in = back.opposite_halfedge(h);
        if (back.face(in).is_valid()) sides.insert(uv[in].x() - 0.5);
      }
      EXPECT_TRUE(sides.count(0.0) && sides.count(2.0)) << v;
    }
    EXPECT_EQ(seam, 49u);
    for (Face f : back.faces()) {
      std::set<bool> right;
      for (Halfedge h : back.halfedges(f)) right.insert(uv[h].x() > 1.25);
      EXPECT_EQ(right.size(), 1u) << "face " << f << " straddles the seam";
    }
    fs::remove_all(store);
    fs::remove(out);
  }
  fs::remove(obj);
}

TEST(SimplifyProperties, VerticesNoFaceUsesAreRemovedUnlessKept) {
  HalfedgeMesh m = charted_grid(20, false);
  for (int i = 0; i < 25; ++i) m.add_vertex(Vec3(2 + i, 0, 0));
  for (bool keep : {false, true}) {
    HalfedgeMesh s = m;
    SimplifyOptions o;
    o.ratio = 0.3;
    o.keep_unreferenced = keep;
    const SimplifyResult r = simplify(s, nullptr, o);
    uint64_t stray = 0;
    for (Vertex v : s.vertices()) stray += s.is_isolated(v);
    EXPECT_EQ(stray, keep ? 25u : 0u);
    EXPECT_EQ(r.unreferenced_removed, keep ? 0u : 25u);
  }
  // on a store of many chunks too
  const std::string ply = test::temp_path("simprops", "stray.ply");
  save_mesh(m, ply);
  const std::string store =
      test::import_test_store(ply, test::temp_path("simprops", "stray.mps"), 100);
  {
    ChunkedMesh cm = ChunkedMesh::open(store, 200 << 10);
    SimplifyOptions o;
    o.ratio = 0.3;
    const SimplifyResult r = simplify(cm, nullptr, o);
    EXPECT_EQ(r.unreferenced_removed, 25u);
    EXPECT_EQ(r.vertices_after, cm.n_vertices());
    uint64_t stray = 0;
    cm.for_each_chunk([&](const Chunk& ch) {
      for (Vertex v : ch.mesh.vertices()) stray += ch.mesh.is_isolated(v);
    });
    EXPECT_EQ(stray, 0u);
  }
  fs::remove_all(store);
  fs::remove(ply);
}

namespace {

/// Mean |c(original vertex) - c interpolated on `s` at its place| over the vertices of the
/// flat grid `m` (z = 0), with c the vertex property "c".
double field_error(const HalfedgeMesh& m, const HalfedgeMesh& s) {
  auto cm = m.get_vertex_property<float>("c"), cs = s.get_vertex_property<float>("c");
  std::vector<std::array<Vertex, 3>> tris;
  for (Face f : s.faces()) {
    std::array<Vertex, 3> t;
    int k = 0;
    for (Vertex v : s.vertices(f)) t[k++] = v;
    tris.push_back(t);
  }
  double sum = 0;
  for (Vertex v : m.vertices()) {
    const Vec3 p = m.position(v);
    double best = 1e9, value = 0;
    for (const auto& t : tris) {
      const Vec3 a = s.position(t[0]), b = s.position(t[1]), c = s.position(t[2]);
      const double d = (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
      if (d == 0) continue;
      const double l1 = ((p.x() - a.x()) * (c.y() - a.y()) - (p.y() - a.y()) * (c.x() - a.x())) / d;
      const double l2 = ((b.x() - a.x()) * (p.y() - a.y()) - (b.y() - a.y()) * (p.x() - a.x())) / d;
      const double l0 = 1 - l1 - l2, out = -std::min({l0, l1, l2});
      if (out < best) {
        best = out;
        value = l0 * cs[t[0]] + l1 * cs[t[1]] + l2 * cs[t[2]];
      }
    }
    sum += std::abs(value - cm[v]);
  }
  return sum / double(m.n_vertices());
}

}  // namespace

TEST(SimplifyProperties, AWeighedAttributeKeepsItsDetail) {
  // A flat grid (every collapse costs nothing in space) carrying a colour-like value with a
  // step at x = 0.3 and a ramp beyond x = 0.7: weighed, the simplification keeps the step.
  const int n = 40;
  HalfedgeMesh m;
  auto c = m.add_vertex_property<float>("c");
  auto label = m.add_vertex_property<int32_t>("label");  // (an int: never weighed)
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) {
      const double x = double(i) / n;
      const Vertex v = m.add_vertex(Vec3(x, double(j) / n, 0));
      c[v] = float(x < 0.3 ? 0.0 : x < 0.7 ? 1.0 : 1.0 + 4 * (x - 0.7));
      label[v] = i * 1000;
    }
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const auto V = [&](int a, int b) { return Vertex(0, uint32_t(b * (n + 1) + a)); };
      m.add_triangle(V(i, j), V(i + 1, j), V(i + 1, j + 1));
      m.add_triangle(V(i, j), V(i + 1, j + 1), V(i, j + 1));
    }
  double plain = 0, weighed = 0;
  for (double w : {0.0, 1.0}) {
    HalfedgeMesh s = m;
    SimplifyOptions o;
    o.ratio = 0.08;
    o.attribute_weight = w;
    const SimplifyResult r = simplify(s, nullptr, o);
    EXPECT_TRUE(r.target_met());
    EXPECT_TRUE(s.check_topology().ok());
    (w > 0 ? weighed : plain) = field_error(m, s);
  }
  EXPECT_LT(weighed, 0.5 * plain) << "weighed " << weighed << ", plain " << plain;
  // naming the attribute does the same; naming another leaves it unweighed
  for (const char* name : {"c", "other"}) {
    HalfedgeMesh s = m;
    SimplifyOptions o;
    o.ratio = 0.08;
    o.attribute_weight = 1.0;
    o.attributes = {name};
    simplify(s, nullptr, o);
    const double e = field_error(m, s);
    if (std::string(name) == "c")
      EXPECT_NEAR(e, weighed, 1e-12);
    else
      EXPECT_NEAR(e, plain, 1e-12);
  }
}
