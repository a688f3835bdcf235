// Files <-> HalfedgeMesh: attributes become properties and come back out with their file
// types; every format round trip; streaming conversion.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "ooc/io/convert.h"
#include "ooc/io/mesh_io.h"

using namespace meshpipe;

namespace {

std::string tmp(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("mp_io_" + std::to_string(::getpid()) + "_" + name))
      .string();
}
std::string write_file(const std::string& name, const std::string& content) {
  std::string p = tmp(name);
  std::ofstream(p, std::ios::binary) << content;
  return p;
}
std::string read_file(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}
void expect_valid(const HalfedgeMesh& m) {
  auto c = m.check_topology();
  EXPECT_TRUE(c.ok()) << (c.errors.empty() ? "" : c.errors.front());
}

const char* kPly =
    "ply\n"
    "format ascii 1.0\n"
    "comment made by hand\n"
    "obj_info scanner X\n"
    "element vertex 4\n"
    "property float x\nproperty float y\nproperty float z\n"
    "property float nx\nproperty float ny\nproperty float nz\n"
    "property uchar red\nproperty uchar green\nproperty uchar blue\n"
    "property float quality\n"
    "element face 2\n"
    "property list uchar int vertex_indices\n"
    "property int material\n"
    "end_header\n"
    "0 0 0 0 0 1 255 128 0 0.5\n"
    "1 0 0 0 0 1 10 20 30 0.25\n"
    "1 1 0 0 0 1 0 0 0 1\n"
    "0 1 0.1 0 0.6 0.8 1 2 3 0.125\n"
    "3 0 1 2 7\n"
    "3 0 2 3 -2\n";

}  // namespace

TEST(MeshIo, PlyAttributesBecomePropertiesAndComeBackByteForByte) {
  const std::string in = write_file("attr.ply", kPly);
  LoadResult r = load_mesh(in);
  HalfedgeMesh& m = r.mesh;
  expect_valid(m);
  ASSERT_EQ(m.n_vertices(), 4u);
  ASSERT_EQ(m.n_faces(), 2u);
  auto normal = m.get_vertex_property<Vec3>("normal");
  auto color = m.get_vertex_property<Vec3>("color");
  auto quality = m.get_vertex_property<float>("quality");
  auto material = m.get_face_property<int32_t>("material");
  ASSERT_TRUE(normal && color && quality && material);
  EXPECT_EQ(normal[m.vertex_handle(3)], Vec3(0, double(0.6f), double(0.8f)));
  EXPECT_DOUBLE_EQ(color[m.vertex_handle(0)][0], 1.0);
  EXPECT_DOUBLE_EQ(color[m.vertex_handle(0)][1], 128.0 / 255.0);
  EXPECT_EQ(quality[m.vertex_handle(2)], 1.0f);
  EXPECT_EQ(material[m.face_handle(0)], 7);
  EXPECT_EQ(material[m.face_handle(1)], -2);
  EXPECT_EQ(m.position(m.vertex_handle(3))[2], double(0.1f));
  EXPECT_EQ(m.metadata().comments, std::vector<std::string>{"made by hand"});
  const std::string out = tmp("attr_out.ply");
  save_mesh(m, out);
  EXPECT_EQ(read_file(out), std::string(kPly));
}

TEST(MeshIo, BinaryPlyRoundTripIsByteIdentical) {
  LoadResult r = load_mesh(write_file("attr2.ply", kPly));
  const std::string a = tmp("bin_a.ply"), b = tmp("bin_b.ply");
  WriteOptions be;
  be.ply_format = "binary_big_endian";
  save_mesh(r.mesh, a, be);
  LoadResult r2 = load_mesh(a);
  EXPECT_EQ(r2.mesh.metadata().source_format, "ply-binary-be");
  save_mesh(r2.mesh, b);  // keeps the source's encoding
  EXPECT_EQ(read_file(a), read_file(b));
  EXPECT_EQ(r2.mesh.positions(), r.mesh.positions());
}

TEST(MeshIo, NewPropertiesAreWritten) {
  LoadResult r = load_mesh(write_file("attr3.ply", kPly));
  auto w = r.mesh.add_vertex_property<float>("weight", 0.f);
  for (Vertex v : r.mesh.vertices()) w[v] = 0.5f * float(v.idx());
  const std::string out = tmp("new_prop.ply");
  save_mesh(r.mesh, out);
  LoadResult back = load_mesh(out);
  auto w2 = back.mesh.get_vertex_property<float>("weight");
  ASSERT_TRUE(w2);
  for (Vertex v : back.mesh.vertices()) EXPECT_EQ(w2[v], 0.5f * float(v.idx()));
}

TEST(MeshIo, ObjCornerAttributesRoundTrip) {
  const std::string obj =
      "mtllib m.mtl\n"
      "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
      "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.5 0.5\n"
      "vn 0 0 1\n"
      "usemtl a\nf 1/1/1 2/2/1 3/3/1\n"
      "usemtl b\nf 1/5/1 3/3/1 4/4/1\n";
  LoadResult r = load_mesh(write_file("c.obj", obj));
  expect_valid(r.mesh);
  auto tc = r.mesh.get_halfedge_property<Vec2>("texcoord");
  ASSERT_TRUE(tc);
  // Corner of vertex 0 in face 1 has vt 5 = (0.5, 0.5), in face 0 vt 1 = (0, 0).
  Halfedge h = r.mesh.halfedge(r.mesh.face_handle(1));
  EXPECT_EQ(r.mesh.to_vertex(h).idx(), 0u);
  EXPECT_EQ(tc[h], Vec2(0.5, 0.5));
  EXPECT_EQ(tc[r.mesh.halfedge(r.mesh.face_handle(0))], Vec2(0, 0));
  const std::string out = tmp("c_out.obj");
  save_mesh(r.mesh, out);
  LoadResult back = load_mesh(out);
  auto tc2 = back.mesh.get_halfedge_property<Vec2>("texcoord");
  auto mat = back.mesh.get_face_property<int32_t>("material");
  ASSERT_TRUE(tc2 && mat);
  for (Face f : back.mesh.faces()) {
    Halfedge a = r.mesh.halfedge(f), b = back.mesh.halfedge(f);
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(tc[a], tc2[b]);
      a = r.mesh.next_halfedge(a);
      b = back.mesh.next_halfedge(b);
    }
  }
  EXPECT_EQ(mat[back.mesh.face_handle(1)], 1);
  EXPECT_EQ(back.mesh.metadata().materials, (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(back.mesh.metadata().mtllibs, std::vector<std::string>{"m.mtl"});
}

TEST(MeshIo, BunnyThroughEveryFormatKeepsPositionsAndFaces) {
  const std::string p = std::string(MESHPIPE_SHARED_DATA) + "/bunny.obj";
  if (!std::filesystem::exists(p)) GTEST_SKIP() << "no " << p;
  LoadResult orig = load_mesh(p);
  for (const char* ext : {"ply", "obj"}) {
    const std::string out = tmp(std::string("bunny.") + ext);
    save_mesh(orig.mesh, out);
    LoadResult back = load_mesh(out);
    EXPECT_EQ(back.mesh.n_vertices(), orig.mesh.n_vertices()) << ext;
    EXPECT_EQ(back.mesh.n_faces(), orig.mesh.n_faces()) << ext;
    EXPECT_EQ(back.mesh.positions(), orig.mesh.positions()) << ext;
    EXPECT_EQ(back.build.edges, 104288u) << ext;
    EXPECT_EQ(back.build.boundary_loops, 5u) << ext;
  }
  // STL keeps only referenced vertices (welded), as float.
  const std::string stl = tmp("bunny.stl");
  save_mesh(orig.mesh, stl);
  LoadResult back = load_mesh(stl);
  EXPECT_EQ(back.mesh.n_faces(), 69451u);
  EXPECT_EQ(back.build.input_vertices, 34834u);
  EXPECT_EQ(back.build.edges, 104288u);
}

TEST(MeshIo, SaveAfterDeletionCompactsIndices) {
  LoadResult r = load_mesh(write_file("del.ply", kPly));
  r.mesh.delete_face(r.mesh.face_handle(0));  // vertex 1 loses its only face
  const std::string out = tmp("del_out.ply");
  save_mesh(r.mesh, out);
  LoadResult back = load_mesh(out);
  expect_valid(back.mesh);
  EXPECT_EQ(back.mesh.n_vertices(), 3u);
  EXPECT_EQ(back.mesh.n_faces(), 1u);
  EXPECT_EQ(back.mesh.get_face_property<int32_t>("material")[back.mesh.face_handle(0)], -2);
}

TEST(MeshIo, ConvertStreamsWithoutRepair) {
  // A bowtie: convert keeps it exactly (no split), load splits it and says so.
  const std::string obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv -1 0 0\nv 0 -1 0\nf 1 2 3\nf 1 4 5\n";
  const std::string in = write_file("bow.obj", obj);
  const std::string out = tmp("bow.ply");
  ConvertReport c = convert_file(in, out);
  EXPECT_EQ(c.vertices, 5u);
  EXPECT_EQ(c.faces, 2u);
  EXPECT_EQ(c.passes, 1);  // a strict OBJ read declares its counts
  ReadOptions lenient;
  lenient.lenient = true;  // ...a lenient one cannot: the writer gets them from a count pass
  EXPECT_EQ(convert_file(in, tmp("bow2.ply"), lenient).passes, 2);
  LoadResult back = load_mesh(out);
  EXPECT_EQ(back.build.input_vertices, 5u);
  EXPECT_EQ(back.build.nonmanifold_vertices, 1u);
  EXPECT_EQ(back.mesh.n_vertices(), 6u);
  EXPECT_THROW(convert_file(in, tmp("bow.xyz")), InvalidArgument);
}

TEST(MeshIo, ErrorsNameTheFile) {
  EXPECT_THROW(load_mesh(tmp("does_not_exist.ply")), IoError);
  const std::string bad = write_file("bad.obj", "v 0 0 0\nv 1 0 0\nf 1 2 3\n");
  try {
    load_mesh(bad);
    FAIL() << "no error";
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("line 3"), std::string::npos) << e.what();
  }
  ReadOptions lenient;
  lenient.lenient = true;
  LoadResult r = load_mesh(bad, lenient);
  EXPECT_EQ(r.read.skipped_faces, 1u);
  EXPECT_EQ(r.mesh.n_faces(), 0u);
}
