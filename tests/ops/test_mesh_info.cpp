// `meshpipe info` counts on real and hand-made files in all three formats.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "ops/mesh_info.h"

using namespace meshpipe;

namespace {

std::string temp_file(const std::string& name, const std::string& content) {
  auto p = std::filesystem::temp_directory_path() /
           ("mp_info_" + std::to_string(::getpid()) + "_" + name);
  std::ofstream(p, std::ios::binary) << content;
  return p.string();
}

uint64_t arity(const MeshInfo& i, uint32_t k) {
  for (auto& [a, n] : i.faces_by_arity)
    if (a == k) return n;
  return 0;
}

}  // namespace

TEST(MeshInfo, BunnyCountsMatchTheDataReadme) {
  const std::string p = std::string(MESHPIPE_SHARED_DATA) + "/bunny.obj";
  if (!std::filesystem::exists(p)) GTEST_SKIP() << "no " << p;
  MeshInfo i = mesh_info(p);
  EXPECT_EQ(i.vertices, 35947u);
  EXPECT_EQ(i.referenced_vertices, 34834u);
  EXPECT_EQ(i.faces, 69451u);
  EXPECT_EQ(arity(i, 3), 69451u);
  EXPECT_EQ(i.edges, 104288u);
  EXPECT_EQ(i.boundary_edges, 223u);
  EXPECT_EQ(i.boundary_loops, 5u);
  EXPECT_EQ(i.components, 1u);
  EXPECT_EQ(i.nonmanifold_edges, 0u);
  EXPECT_EQ(i.nonmanifold_vertices, 0u);
  EXPECT_EQ(i.degenerate_faces, 0u);
  EXPECT_FALSE(i.bbox.empty());
  EXPECT_GT(i.peak_rss_bytes, 0u);
}

TEST(MeshInfo, ObjWithQuadsNgonsTexcoordsAndNegativeIndices) {
  // A 2x1 strip of quads, a pentagon cap and a triangle, with vt/vn and relative indices;
  // plus one unreferenced vertex and one face with a repeated index.
  const std::string obj =
      "# test\n"
      "mtllib a.mtl\n"
      "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nv 1 1 0\nv 2 1 0\n"
      "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
      "vn 0 0 1\n"
      "usemtl stone\n"
      "f 1/1/1 2/2/1 5/3/1 4/4/1\n"
      "f -5/1/1 -4/2/1 -1/3/1 -2/4/1\n"  // 2 3 6 5
      "v 3 0.5 0\nv 2.5 1.5 0\nv 1.5 1.6 0\n"
      "f 3 7 8 9 -4\n"  // pentagon 3 7 8 9 6
      "v 9 9 9\n"
      "f 1 2 1\n"
      "o ignored\ns 1\n";
  MeshInfo i = mesh_info(temp_file("a.obj", obj));
  EXPECT_EQ(i.vertices, 10u);
  EXPECT_EQ(i.referenced_vertices, 9u);
  EXPECT_EQ(i.faces, 4u);
  EXPECT_EQ(arity(i, 3), 1u);
  EXPECT_EQ(arity(i, 4), 2u);
  EXPECT_EQ(arity(i, 5), 1u);
  EXPECT_EQ(i.degenerate_faces, 1u);
  // Edges: quads 7 distinct, pentagon adds 4 (3-7, 7-8, 8-9, 9-6), degenerate face adds
  // nothing new (1-2 exists; a self edge 1-1 is not an edge).
  EXPECT_EQ(i.edges, 11u);
  EXPECT_EQ(i.boundary_edges, 9u);
  EXPECT_EQ(i.boundary_loops, 1u);
  EXPECT_EQ(i.components, 1u);
  EXPECT_EQ(i.ignored_lines, 2u);
}

TEST(MeshInfo, PlyTristripsAndNonManifold) {
  // 6 vertices in two rows: a strip of 4 triangles, then after a -1 restart a strip of one
  // triangle that shares edge 0-1 in the same direction (a badly oriented edge).
  const std::string ply =
      "ply\nformat ascii 1.0\ncomment strips\nelement vertex 7\n"
      "property float x\nproperty float y\nproperty float z\n"
      "element tristrips 1\nproperty list int int vertex_indices\nend_header\n"
      "0 0 0\n0 1 0\n1 0 0\n1 1 0\n2 0 0\n2 1 0\n0 0 1\n"
      "10 0 1 2 3 4 5 -1 0 1 6\n";
  MeshInfo i = mesh_info(temp_file("s.ply", ply));
  EXPECT_EQ(i.tristrips, 1u);
  EXPECT_EQ(i.faces, 5u);
  EXPECT_EQ(arity(i, 3), 5u);
  EXPECT_EQ(i.edges, 9u + 2u);
  EXPECT_EQ(i.nonmanifold_edges, 0u);  // 0-1 is used by two faces only
  EXPECT_EQ(i.inconsistent_edges, 1u);
  EXPECT_EQ(i.components, 1u);
}

TEST(MeshInfo, StlIsWelded) {
  // A closed tetrahedron as ascii STL: 4 facets, 12 corners, 4 distinct vertices.
  auto facet = [](const char* a, const char* b, const char* c) {
    return std::string("facet normal 0 0 0\nouter loop\nvertex ") + a + "\nvertex " + b +
           "\nvertex " + c + "\nendloop\nendfacet\n";
  };
  const char *A = "0 0 0", *B = "1 0 0", *C = "0 1 0", *D = "0 0 1";
  std::string stl = "solid t\n" + facet(A, C, B) + facet(A, B, D) + facet(B, C, D) +
                    facet(C, A, D) + "endsolid t\n";
  MeshInfo i = mesh_info(temp_file("t.stl", stl));
  EXPECT_EQ(i.vertices, 4u);
  EXPECT_EQ(i.faces, 4u);
  EXPECT_EQ(i.edges, 6u);
  EXPECT_EQ(i.boundary_edges, 0u);
  EXPECT_EQ(i.boundary_loops, 0u);
  EXPECT_EQ(i.components, 1u);
}

TEST(MeshInfo, JsonHasEveryKey) {
  const std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
  std::string j = to_json(mesh_info(temp_file("j.ply", ply)));
  for (const char* k :
       {"\"vertices\": 3", "\"referenced_vertices\": 3", "\"faces\": 1",
        "\"faces_by_arity\": {\"3\": 1}", "\"edges\": 3", "\"boundary_edges\": 3",
        "\"boundary_loops\": 1", "\"components\": 1", "\"nonmanifold_edges\": 0",
        "\"nonmanifold_vertices\": 0", "\"degenerate_faces\": 0", "\"bbox_min\": [0, 0, 0]",
        "\"bbox_max\": [1, 1, 0]", "\"seconds\": ", "\"peak_rss_bytes\": "})
    EXPECT_NE(j.find(k), std::string::npos) << k << " missing in " << j;
}
