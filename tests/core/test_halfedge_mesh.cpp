// Exact-topology tests of the halfedge mesh: construction, traversal, circulators, deletion
// with garbage collection (connectivity validated after every mutation) and properties.
#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include "core/halfedge_mesh.h"

using namespace meshpipe;

namespace {

void expect_valid(const HalfedgeMesh& m) {
  auto c = m.check_topology();
  EXPECT_TRUE(c.ok()) << (c.errors.empty() ? "" : c.errors.front());
}

/// Closed tetrahedron.
HalfedgeMesh tetrahedron() {
  HalfedgeMesh m;
  Vertex a = m.add_vertex(Vec3(0, 0, 0)), b = m.add_vertex(Vec3(1, 0, 0)),
         c = m.add_vertex(Vec3(0, 1, 0)), d = m.add_vertex(Vec3(0, 0, 1));
  m.add_triangle(a, c, b);
  m.add_triangle(a, b, d);
  m.add_triangle(b, c, d);
  m.add_triangle(c, a, d);
  return m;
}

/// n x n grid of quads (open, one boundary loop).
HalfedgeMesh grid(int n, bool triangles = false) {
  HalfedgeMesh m;
  std::vector<Vertex> v;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) v.push_back(m.add_vertex(Vec3(i, j, 0)));
  auto id = [&](int i, int j) { return v[j * (n + 1) + i]; };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      if (triangles) {
        m.add_triangle(id(i, j), id(i + 1, j), id(i + 1, j + 1));
        m.add_triangle(id(i, j), id(i + 1, j + 1), id(i, j + 1));
      } else {
        m.add_quad(id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
      }
    }
  return m;
}

size_t count_boundary_edges(const HalfedgeMesh& m) {
  size_t n = 0;
  for (Edge e : m.edges()) n += m.is_boundary(e);
  return n;
}

}  // namespace

TEST(HalfedgeMesh, SingleTriangle) {
  HalfedgeMesh m;
  Vertex v0 = m.add_vertex(Vec3(0, 0, 0));
  Vertex v1 = m.add_vertex(Vec3(1, 0, 1));
  Vertex v2 = m.add_vertex(Vec3(0, 1, 0));
  Face f = m.add_triangle(v0, v1, v2);
  expect_valid(m);
  EXPECT_EQ(m.n_vertices(), 3u);
  EXPECT_EQ(m.n_edges(), 3u);
  EXPECT_EQ(m.n_halfedges(), 6u);
  EXPECT_EQ(m.n_faces(), 1u);
  EXPECT_TRUE(m.is_boundary(v0));
  EXPECT_TRUE(m.is_boundary(f));
  std::vector<Vertex> fv;
  for (Vertex v : m.vertices(f)) fv.push_back(v);
  ASSERT_EQ(fv.size(), 3u);
  // The loop is v0 -> v1 -> v2 in some rotation.
  auto it = std::find(fv.begin(), fv.end(), v0);
  ASSERT_NE(it, fv.end());
  std::rotate(fv.begin(), it, fv.end());
  EXPECT_EQ(fv, (std::vector<Vertex>{v0, v1, v2}));
  Halfedge h = m.find_halfedge(v0, v1);
  ASSERT_TRUE(h.is_valid());
  EXPECT_EQ(m.from_vertex(h), v0);
  EXPECT_EQ(m.to_vertex(h), v1);
  EXPECT_EQ(m.face(h), f);
  EXPECT_EQ(m.to_vertex(m.next_halfedge(h)), v2);
  EXPECT_EQ(m.prev_halfedge(m.next_halfedge(h)), h);
  EXPECT_TRUE(m.is_boundary(m.opposite_halfedge(h)));
  EXPECT_EQ(m.edge(h), m.edge(m.opposite_halfedge(h)));
  EXPECT_EQ(m.halfedge(f).is_valid(), true);
  EXPECT_EQ(m.from_vertex(m.halfedge(v0)), v0);
  EXPECT_EQ(m.valence(v0), 2u);
  EXPECT_EQ(m.faces(v0), std::vector<Face>{f});
  EXPECT_EQ(m.position(v1), Vec3(1, 0, 1));
}

TEST(HalfedgeMesh, TetrahedronIsClosed) {
  HalfedgeMesh m = tetrahedron();
  expect_valid(m);
  EXPECT_EQ(m.n_vertices(), 4u);
  EXPECT_EQ(m.n_edges(), 6u);
  EXPECT_EQ(m.n_faces(), 4u);
  EXPECT_EQ(count_boundary_edges(m), 0u);
  for (Vertex v : m.vertices()) {
    EXPECT_FALSE(m.is_boundary(v));
    EXPECT_EQ(m.valence(v), 3u);
    EXPECT_EQ(m.faces(v).size(), 3u);
    std::set<uint32_t> ring;
    for (Vertex w : m.vertices(v)) ring.insert(w.idx());
    EXPECT_EQ(ring.size(), 3u);
    EXPECT_EQ(ring.count(v.idx()), 0u);
  }
  EXPECT_TRUE(m.is_triangle_mesh());
}

TEST(HalfedgeMesh, QuadGridCounts) {
  HalfedgeMesh m = grid(4);
  expect_valid(m);
  EXPECT_EQ(m.n_vertices(), 25u);
  EXPECT_EQ(m.n_faces(), 16u);
  EXPECT_EQ(m.n_edges(), 40u);  // 2 * 4 * 5
  EXPECT_EQ(count_boundary_edges(m), 16u);
  EXPECT_FALSE(m.is_triangle_mesh());
  // Interior vertex (2,2) = index 12 has valence 4, corner (0,0) valence 2.
  EXPECT_EQ(m.valence(m.vertex_handle(12)), 4u);
  EXPECT_FALSE(m.is_boundary(m.vertex_handle(12)));
  EXPECT_EQ(m.valence(m.vertex_handle(0)), 2u);
  EXPECT_EQ(m.faces(m.vertex_handle(0)).size(), 1u);
  EXPECT_EQ(m.faces(m.vertex_handle(2)).size(), 2u);
  for (Face f : m.faces()) EXPECT_EQ(m.valence(f), 4u);
}

TEST(HalfedgeMesh, FacesInAnyOrderNeedPatchRelinking) {
  // Add the triangles of a fan around a centre in an order that creates separate patches
  // first, then joins them (exercises the patch re-linking of add_face).
  HalfedgeMesh m;
  Vertex c = m.add_vertex(Vec3(0, 0, 0));
  std::vector<Vertex> r;
  for (int i = 0; i < 6; ++i)
    r.push_back(m.add_vertex(Vec3(std::cos(i * M_PI / 3), std::sin(i * M_PI / 3), 0)));
  for (int i : {0, 3, 1, 4, 2, 5}) {
    m.add_triangle(c, r[i], r[(i + 1) % 6]);
    expect_valid(m);
    if (i == 3) {
      EXPECT_FALSE(m.is_manifold(c));  // two separate fans for now
    }
  }
  EXPECT_TRUE(m.is_manifold(c));
  EXPECT_FALSE(m.is_boundary(c));
  EXPECT_EQ(m.valence(c), 6u);
  EXPECT_EQ(count_boundary_edges(m), 6u);
}

TEST(HalfedgeMesh, RejectsNonManifoldFaces) {
  HalfedgeMesh m;
  Vertex a = m.add_vertex(Vec3(0, 0, 0)), b = m.add_vertex(Vec3(1, 0, 0)),
         c = m.add_vertex(Vec3(0, 1, 0)), d = m.add_vertex(Vec3(0, -1, 0)),
         e = m.add_vertex(Vec3(0, 0, 1));
  m.add_triangle(a, b, c);
  m.add_triangle(b, a, d);
  // A third face on edge a-b is a complex edge.
  EXPECT_THROW(m.add_triangle(a, b, e), TopologyError);
  EXPECT_THROW(m.add_triangle(a, a, e), TopologyError);
  EXPECT_THROW(m.add_face({a, b}), InvalidArgument);
  EXPECT_THROW(m.add_triangle(a, b, Vertex()), InvalidArgument);
  expect_valid(m);
  EXPECT_EQ(m.n_faces(), 2u);
}

TEST(HalfedgeMesh, DeleteFaceAndCollectGarbage) {
  HalfedgeMesh m = grid(3, true);
  auto fp = m.add_face_property<int32_t>("id", -1);
  auto vp = m.add_vertex_property<Vec3>("tag", Vec3::Zero());
  for (Face f : m.faces()) fp[f] = static_cast<int32_t>(f.idx());
  for (Vertex v : m.vertices()) vp[v] = m.position(v);
  const size_t nf = m.n_faces();
  // Delete the two triangles of the corner cell (0,0): vertex 0 becomes isolated and goes.
  m.delete_face(m.face_handle(0));
  expect_valid(m);
  m.delete_face(m.face_handle(1));
  expect_valid(m);
  EXPECT_EQ(m.n_faces(), nf - 2);
  EXPECT_TRUE(m.is_deleted(m.vertex_handle(0)));
  EXPECT_EQ(m.n_vertices(), 15u);
  m.garbage_collection();
  expect_valid(m);
  EXPECT_FALSE(m.has_garbage());
  EXPECT_EQ(m.faces_size(), nf - 2);
  EXPECT_EQ(m.vertices_size(), 15u);
  // Properties moved in step: surviving faces keep their ids in order, vertices their tag.
  int32_t expect = 2;
  for (Face f : m.faces()) EXPECT_EQ(fp[f], expect++);
  for (Vertex v : m.vertices()) EXPECT_EQ(vp[v], m.position(v));
}

TEST(HalfedgeMesh, DeleteVertexAndEdge) {
  HalfedgeMesh m = grid(4);
  Vertex centre = m.vertex_handle(12);
  m.delete_vertex(centre);
  expect_valid(m);
  EXPECT_EQ(m.n_faces(), 12u);
  EXPECT_EQ(m.n_vertices(), 24u);
  Edge e = m.find_edge(m.vertex_handle(0), m.vertex_handle(1));
  ASSERT_TRUE(e.is_valid());
  m.delete_edge(e);
  expect_valid(m);
  EXPECT_EQ(m.n_faces(), 11u);
  // Vertex (1,1) now joins two faces that only touch diagonally.
  EXPECT_FALSE(m.is_manifold(m.vertex_handle(6)));
  m.garbage_collection();
  expect_valid(m);
  EXPECT_EQ(m.n_faces(), 11u);
  EXPECT_EQ(m.faces_size(), 11u);
  // A hole in the middle plus the outer boundary: 16 + 8 boundary edges minus the corner
  // cell's two outer ones, plus the two inner sides of the removed corner cell.
  EXPECT_EQ(count_boundary_edges(m), 24u);
}

TEST(HalfedgeMesh, DeleteEverything) {
  HalfedgeMesh m = tetrahedron();
  for (Face f : m.faces()) m.delete_face(f);
  expect_valid(m);
  EXPECT_EQ(m.n_faces(), 0u);
  EXPECT_EQ(m.n_edges(), 0u);
  EXPECT_EQ(m.n_vertices(), 0u);
  m.garbage_collection();
  expect_valid(m);
  EXPECT_EQ(m.vertices_size(), 0u);
}

TEST(HalfedgeMesh, PropertiesApi) {
  HalfedgeMesh m = tetrahedron();
  auto p = m.add_edge_property<Vec3>("my_prop");
  EXPECT_TRUE(m.has_edge_property("my_prop"));
  EXPECT_TRUE(m.has_edge_property<Vec3>("my_prop"));
  EXPECT_FALSE(m.has_edge_property<float>("my_prop"));
  Edge e0 = m.edge_handle(0);
  p[e0] = Vec3(1, 1, 1);
  EXPECT_EQ(m.get_edge_property<Vec3>("my_prop")[e0], Vec3(1, 1, 1));
  EXPECT_THROW(m.add_edge_property<Vec3>("my_prop"), InvalidArgument);
  EXPECT_THROW(m.add_vertex_property<float>("mp:point"), InvalidArgument);
  auto q = m.vertex_property<float>("w", 2.5f);
  EXPECT_EQ(q[m.vertex_handle(3)], 2.5f);
  auto q2 = m.vertex_property<float>("w");  // get-or-add returns the same array
  q2[m.vertex_handle(3)] = 4.f;
  EXPECT_EQ(q[m.vertex_handle(3)], 4.f);
  EXPECT_THROW(m.vertex_property<int32_t>("w"), InvalidArgument);
  // New vertices extend the property with its default.
  Vertex v = m.add_vertex(Vec3(5, 5, 5));
  EXPECT_EQ(q[v], 2.5f);
  EXPECT_EQ(m.vertex_properties(), std::vector<std::string>{"w"});
  EXPECT_TRUE(m.remove_vertex_property(q));
  EXPECT_FALSE(m.has_vertex_property("w"));
  EXPECT_THROW(p.at(Edge(0, 99)), InvalidArgument);
}

TEST(HalfedgeMesh, CopyIsDeep) {
  HalfedgeMesh a = tetrahedron();
  auto pa = a.add_vertex_property<int32_t>("i", 7);
  HalfedgeMesh b = a;
  auto pb = b.get_vertex_property<int32_t>("i");
  pb[b.vertex_handle(0)] = 9;
  EXPECT_EQ(pa[a.vertex_handle(0)], 7);
  b.delete_face(b.face_handle(0));
  expect_valid(a);
  expect_valid(b);
  EXPECT_EQ(a.n_faces(), 4u);
  EXPECT_EQ(b.n_faces(), 3u);
}

TEST(HalfedgeMesh, ChunkIdInHandles) {
  HalfedgeMesh m(7);
  Vertex v = m.add_vertex(Vec3(0, 0, 0));
  EXPECT_EQ(v.chunk(), 7u);
  EXPECT_EQ(v.idx(), 0u);
  EXPECT_EQ(v.id(), (uint64_t(7) << 32));
}

// ---------------------------------------------------------------- build_from_polygons

namespace {
struct Soup {
  std::vector<uint64_t> offsets{0}, indices;
  void face(std::initializer_list<uint64_t> f) {
    indices.insert(indices.end(), f);
    offsets.push_back(indices.size());
  }
  size_t n() const { return offsets.size() - 1; }
};
HalfedgeMesh with_vertices(int n) {
  HalfedgeMesh m;
  for (int i = 0; i < n; ++i) m.add_vertex(Vec3(i, i * i, 0));
  return m;
}
}  // namespace

TEST(BuildFromPolygons, ManifoldInputMatchesIncremental) {
  // The 4x4 triangle grid built both ways gives identical counts and valid topology.
  HalfedgeMesh inc = grid(4, true);
  HalfedgeMesh bulk;
  Soup s;
  for (Vertex v : inc.vertices()) bulk.add_vertex(inc.position(v));
  for (Face f : inc.faces()) {
    std::vector<uint64_t> ids;
    for (Vertex v : inc.vertices(f)) ids.push_back(v.idx());
    s.indices.insert(s.indices.end(), ids.begin(), ids.end());
    s.offsets.push_back(s.indices.size());
  }
  BuildReport r = bulk.build_from_polygons(s.offsets.data(), s.indices.data(), s.n());
  expect_valid(bulk);
  EXPECT_EQ(r.edges, inc.n_edges());
  EXPECT_EQ(r.boundary_edges, 16u);
  EXPECT_EQ(r.boundary_loops, 1u);
  EXPECT_EQ(r.components, 1u);
  EXPECT_EQ(r.nonmanifold_edges + r.nonmanifold_vertices + r.degenerate_faces, 0u);
  EXPECT_EQ(bulk.n_edges(), inc.n_edges());
  EXPECT_EQ(count_boundary_edges(bulk), 16u);
  // Face corners keep input order starting at halfedge(f).
  for (size_t f = 0; f < s.n(); ++f) {
    std::vector<uint64_t> got;
    for (Vertex v : bulk.vertices(bulk.face_handle(static_cast<uint32_t>(f))))
      got.push_back(v.idx());
    EXPECT_EQ(got, std::vector<uint64_t>(s.indices.begin() + s.offsets[f],
                                         s.indices.begin() + s.offsets[f + 1]));
  }
}

TEST(BuildFromPolygons, BowtieVertexIsSplit) {
  // Two triangles touching at vertex 0 only.
  HalfedgeMesh m = with_vertices(5);
  auto tag = m.add_vertex_property<int32_t>("tag", 0);
  for (Vertex v : m.vertices()) tag[v] = 100 + static_cast<int32_t>(v.idx());
  Soup s;
  s.face({0, 1, 2});
  s.face({0, 3, 4});
  BuildReport r = m.build_from_polygons(s.offsets.data(), s.indices.data(), s.n());
  expect_valid(m);
  EXPECT_EQ(r.nonmanifold_vertices, 1u);
  EXPECT_EQ(r.split_vertices, 1u);
  EXPECT_EQ(r.vertices_added, 1u);
  EXPECT_EQ(r.components, 1u);      // connected through the shared vertex
  EXPECT_EQ(r.boundary_loops, 1u);  // the two triangles' rims touch at vertex 0
  EXPECT_EQ(m.n_vertices(), 6u);
  // The copy carries the original's position and properties.
  EXPECT_EQ(m.position(m.vertex_handle(5)), m.position(m.vertex_handle(0)));
  EXPECT_EQ(tag[m.vertex_handle(5)], 100);
}

TEST(BuildFromPolygons, NonManifoldEdgeIsCut) {
  // Three triangles on edge 0-1 (a "book").
  HalfedgeMesh m = with_vertices(5);
  Soup s;
  s.face({0, 1, 2});
  s.face({1, 0, 3});
  s.face({0, 1, 4});
  BuildReport r = m.build_from_polygons(s.offsets.data(), s.indices.data(), s.n());
  expect_valid(m);
  EXPECT_EQ(r.nonmanifold_edges, 1u);
  EXPECT_EQ(r.edges, 7u);
  EXPECT_EQ(r.boundary_edges, 6u);
  EXPECT_EQ(r.nonmanifold_vertices, 0u);  // fans joined through the shared edge
  EXPECT_EQ(r.split_vertices, 2u);        // the third page gets its own copies of 0 and 1
  EXPECT_EQ(m.n_faces(), 3u);
  EXPECT_EQ(m.n_vertices(), 7u);
}

TEST(BuildFromPolygons, DegenerateFacesDroppedAndCounted) {
  HalfedgeMesh m = with_vertices(4);
  Soup s;
  s.face({0, 1, 2});
  s.face({0, 0, 3});
  s.face({1, 3, 2, 3});
  s.face({2, 1, 3});
  std::vector<uint64_t> src;
  BuildReport r = m.build_from_polygons(s.offsets.data(), s.indices.data(), s.n(), &src);
  expect_valid(m);
  EXPECT_EQ(r.degenerate_faces, 2u);
  EXPECT_EQ(r.input_faces, 4u);
  EXPECT_EQ(r.faces_by_arity[0], 3u);
  EXPECT_EQ(r.faces_by_arity[1], 1u);
  EXPECT_EQ(m.n_faces(), 2u);
  EXPECT_EQ(src, (std::vector<uint64_t>{0, 3}));
}

TEST(BuildFromPolygons, InconsistentOrientationKeepsValidStructure) {
  HalfedgeMesh m = with_vertices(4);
  Soup s;
  s.face({0, 1, 2});
  s.face({0, 1, 3});  // same direction on edge 0-1
  BuildReport r = m.build_from_polygons(s.offsets.data(), s.indices.data(), s.n());
  expect_valid(m);
  EXPECT_EQ(r.inconsistent_edges, 1u);
  EXPECT_EQ(m.n_faces(), 2u);
}

TEST(BuildFromPolygons, UnreferencedVerticesAndRangeCheck) {
  HalfedgeMesh m = with_vertices(5);
  Soup s;
  s.face({0, 1, 2});
  BuildReport r = m.build_from_polygons(s.offsets.data(), s.indices.data(), s.n());
  EXPECT_EQ(r.referenced_vertices, 3u);
  EXPECT_EQ(m.n_vertices(), 5u);
  EXPECT_TRUE(m.is_isolated(m.vertex_handle(4)));
  expect_valid(m);
  HalfedgeMesh bad = with_vertices(3);
  Soup t;
  t.face({0, 1, 7});
  EXPECT_THROW(bad.build_from_polygons(t.offsets.data(), t.indices.data(), t.n()), InvalidArgument);
}

TEST(BuildFromPolygons, MixedPolygonsClosedCube) {
  // A cube of 6 quads, one of them split into two triangles: closed, 1 component.
  HalfedgeMesh m;
  for (int i = 0; i < 8; ++i) m.add_vertex(Vec3(i & 1, (i >> 1) & 1, (i >> 2) & 1));
  Soup s;
  s.face({0, 2, 3, 1});
  s.face({4, 5, 7, 6});
  s.face({0, 1, 5, 4});
  s.face({2, 6, 7, 3});
  s.face({0, 4, 6});
  s.face({0, 6, 2});
  s.face({1, 3, 7, 5});
  BuildReport r = m.build_from_polygons(s.offsets.data(), s.indices.data(), s.n());
  expect_valid(m);
  EXPECT_EQ(r.edges, 13u);
  EXPECT_EQ(r.boundary_edges, 0u);
  EXPECT_EQ(r.boundary_loops, 0u);
  EXPECT_EQ(r.components, 1u);
  EXPECT_EQ(count_boundary_edges(m), 0u);
  for (Vertex v : m.vertices()) EXPECT_FALSE(m.is_boundary(v));
}

TEST(BuildFromPolygons, KeptVertexJoinsItsFans) {
  // The bowtie again, with vertex 0 kept: one vertex with two fans, valid structure.
  HalfedgeMesh m = with_vertices(5);
  Soup s;
  s.face({0, 1, 2});
  s.face({0, 3, 4});
  std::vector<uint8_t> keep{1, 0, 0, 0, 0};
  BuildReport r = m.build_from_polygons(s.offsets.data(), s.indices.data(), s.n(), nullptr, &keep);
  expect_valid(m);
  EXPECT_EQ(r.vertices_added, 0u);
  EXPECT_EQ(m.n_vertices(), 5u);
  EXPECT_FALSE(m.is_manifold(m.vertex_handle(0)));
  EXPECT_EQ(m.faces(m.vertex_handle(0)).size(), 2u);
  EXPECT_EQ(m.valence(m.vertex_handle(0)), 4u);
}

TEST(BuildFromPolygons, KeptVertexSplitsOffAClosedFan) {
  // Vertex 0 has an open fan (one triangle) and a closed cone (a tetrahedron around it):
  // the cone cannot join the open fan's cycle and becomes its own copy.
  HalfedgeMesh m = with_vertices(6);
  Soup s;
  s.face({0, 1, 2});  // open fan
  s.face({0, 3, 4});  // closed cone 0-3-4-5 (tetrahedron)
  s.face({0, 4, 5});
  s.face({0, 5, 3});
  s.face({3, 5, 4});
  std::vector<uint8_t> keep{1, 0, 0, 0, 0, 0};
  BuildReport r = m.build_from_polygons(s.offsets.data(), s.indices.data(), s.n(), nullptr, &keep);
  expect_valid(m);
  EXPECT_EQ(r.vertices_added, 1u);
  EXPECT_EQ(m.faces(m.vertex_handle(0)).size(), 1u);
  EXPECT_EQ(m.faces(m.vertex_handle(6)).size(), 3u);
}
