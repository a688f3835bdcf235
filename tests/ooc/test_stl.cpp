// Tests of the STL reader and writer (ooc/io/stl_io.h). Format reference: 3D Systems,
// "StereoLithography Interface Specification", 1988.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "core/error.h"
#include "ooc/io/stl_io.h"
#include "ooc/stream_test_util.h"

namespace meshpipe {
namespace {

using test::CollectingSink;
using test::read_error_of;
using test::TempFile;
using Faces = std::vector<std::vector<uint64_t>>;

/// A triangle as stored in STL: normal, then three corners.
struct Tri {
  std::array<float, 3> n;
  std::array<float, 9> v;
};

std::array<float, 3> corner(int i) {
  return {float(i & 1), float((i >> 1) & 1), float(i >> 2)};
}

/// The unit cube as 12 triangles over corners c(i) = (i&1, i>>1&1, i>>2).
std::vector<Tri> cube() {
  const int t[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                        {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  const std::array<float, 3> n[6] = {{0, 0, -1}, {0, 0, 1},  {0, -1, 0},
                                     {0, 1, 0},  {-1, 0, 0}, {1, 0, 0}};
  std::vector<Tri> r;
  for (int i = 0; i < 12; ++i) {
    Tri tri;
    tri.n = n[i / 2];
    for (int c = 0; c < 3; ++c) {
      auto p = corner(t[i][c]);
      std::copy(p.begin(), p.end(), tri.v.begin() + 3 * c);
    }
    r.push_back(tri);
  }
  return r;
}

// What reading the cube with welding must give: vertices in order of first use.
const std::vector<double> kCubePositions = {0, 0, 0, 0, 1, 0, 1, 0, 0, 1, 1, 0,
                                            0, 0, 1, 1, 0, 1, 0, 1, 1, 1, 1, 1};
const Faces kCubeFaces = {{0, 1, 2}, {2, 1, 3}, {4, 5, 6}, {5, 7, 6}, {0, 2, 4}, {2, 5, 4},
                          {1, 6, 3}, {3, 6, 7}, {0, 4, 1}, {1, 4, 6}, {2, 3, 5}, {3, 7, 5}};

std::vector<double> normals_of(const std::vector<Tri>& tris) {
  std::vector<double> r;
  for (const Tri& t : tris) r.insert(r.end(), t.n.begin(), t.n.end());
  return r;
}

void put_u32(std::string& s, uint32_t v) {
  for (int i = 0; i < 4; ++i) s += char((v >> (8 * i)) & 0xFF);
}
void put_f32(std::string& s, float f) {
  uint32_t u;
  std::memcpy(&u, &f, 4);
  put_u32(s, u);
}

/// A binary STL: 80-byte header (NUL padded), count (announced, default: tris.size()), records.
std::string binary_stl(const std::string& header, const std::vector<Tri>& tris,
                       const std::vector<uint16_t>& attributes = {}, int64_t announced = -1) {
  std::string s = header;
  s.resize(80, '\0');
  put_u32(s, uint32_t(announced >= 0 ? uint64_t(announced) : tris.size()));
  for (size_t i = 0; i < tris.size(); ++i) {
    for (float x : tris[i].n) put_f32(s, x);
    for (float x : tris[i].v) put_f32(s, x);
    uint16_t a = i < attributes.size() ? attributes[i] : 0;
    s += char(a & 0xFF);
    s += char(a >> 8);
  }
  return s;
}

std::string number(float x) {
  char buf[64];
  return std::string(buf, std::to_chars(buf, buf + 64, x).ptr);
}

/// An ascii STL of `tris` in the plain layout of the specification.
std::string ascii_stl(const std::string& name, const std::vector<Tri>& tris) {
  std::string s = "solid " + name + "\n";
  for (const Tri& t : tris) {
    s += " facet normal " + number(t.n[0]) + " " + number(t.n[1]) + " " + number(t.n[2]) + "\n";
    s += "  outer loop\n";
    for (int c = 0; c < 3; ++c) {
      s += "   vertex " + number(t.v[3 * c]) + " " + number(t.v[3 * c + 1]) + " " +
           number(t.v[3 * c + 2]) + "\n";
    }
    s += "  endloop\n endfacet\n";
  }
  return s + "endsolid " + name + "\n";
}

CollectingSink read_bytes(const std::string& bytes, const ReadOptions& options = {}) {
  TempFile file("t.stl");
  file.write(bytes);
  CollectingSink sink;
  ReadStats stats = read_stl(file.path(), sink, options);
  EXPECT_TRUE(sink.errors.empty()) << sink.errors.front();
  EXPECT_EQ(sink.ends, 1);
  EXPECT_EQ(stats.faces, sink.n_faces());
  EXPECT_EQ(stats.vertices, sink.n_vertices());
  return sink;
}

/// The FormatError message reading `bytes` gives, the file name replaced by "FILE"; empty if
/// nothing is thrown.
std::string read_error(const std::string& bytes, bool lenient = false) {
  return read_error_of(read_stl, "bad.stl", bytes, lenient);
}

TEST(StlRead, BinaryCubeWeldsToEightVertices) {
  CollectingSink s = read_bytes(binary_stl("MeshPipe test cube", cube()));
  const StreamHeader& h = s.header;
  EXPECT_EQ(h.precision, Precision::Float32);
  EXPECT_EQ(h.face_count, 12u);
  EXPECT_FALSE(h.vertex_count.has_value());
  EXPECT_EQ(h.metadata.source_format, "stl-binary");
  EXPECT_EQ(h.metadata.stl_header, "MeshPipe test cube");
  ASSERT_EQ(h.metadata.face_attributes.size(), 1u);  // no stl_attribute: all zero
  EXPECT_EQ(h.metadata.face_attributes[0].name, "normal");
  EXPECT_EQ(h.metadata.face_attributes[0].components, 3);
  EXPECT_EQ(h.metadata.face_attributes[0].file_type, ScalarType::Float32);
  EXPECT_TRUE(h.metadata.vertex_attributes.empty());
  EXPECT_TRUE(h.metadata.corner_attributes.empty());
  EXPECT_TRUE(test::same_bits(s.positions, kCubePositions));
  EXPECT_EQ(s.faces, kCubeFaces);
  EXPECT_TRUE(test::same_bits(s.face_attrs[0], normals_of(cube())));
  EXPECT_EQ(s.stats.bytes, 84u + 12 * 50);
}

TEST(StlRead, BinaryCubeWithoutWelding) {
  ReadOptions options;
  options.weld_stl = false;
  CollectingSink s = read_bytes(binary_stl("", cube()), options);
  EXPECT_EQ(s.header.vertex_count, 36u);
  EXPECT_EQ(s.header.metadata.stl_header, "");
  ASSERT_EQ(s.n_vertices(), 36u);
  for (uint64_t f = 0; f < 12; ++f)
    EXPECT_EQ(s.faces[f], (std::vector<uint64_t>{3 * f, 3 * f + 1, 3 * f + 2}));
  std::vector<double> expected;
  for (const Tri& t : cube()) expected.insert(expected.end(), t.v.begin(), t.v.end());
  EXPECT_TRUE(test::same_bits(s.positions, expected));
}

TEST(StlRead, WeldingIsOnExactBits) {
  std::vector<Tri> tris = {
      {{0, 0, 1}, {0.0f, 0, 0, 1, 0, 0, 0, 1, 0}},
      {{0, 0, 1}, {-0.0f, 0, 0, 1, 0, 0, 0, std::nextafter(1.0f, 2.0f), 0}},
  };
  CollectingSink s = read_bytes(binary_stl("", tris));
  EXPECT_EQ(s.faces, (Faces{{0, 1, 2}, {3, 1, 4}}));
}

TEST(StlRead, BinaryStartingWithSolidIsBinary) {
  CollectingSink s = read_bytes(binary_stl("solid cube exported as binary", cube()));
  EXPECT_EQ(s.header.metadata.source_format, "stl-binary");
  EXPECT_EQ(s.header.metadata.stl_header, "solid cube exported as binary");
  EXPECT_EQ(s.n_vertices(), 8u);
  EXPECT_EQ(s.faces, kCubeFaces);
}

TEST(StlRead, BinaryHeaderOfAllSpacesIsKept) {
  CollectingSink s = read_bytes(binary_stl(std::string(80, ' '), cube()));
  EXPECT_EQ(s.header.metadata.stl_header, std::string(80, ' '));
}

TEST(StlRead, NonZeroAttributeBytesBecomeAFaceAttribute) {
  std::vector<uint16_t> attrs(12, 0);
  attrs[3] = 0x7C1F;
  attrs[11] = 1;
  CollectingSink s = read_bytes(binary_stl("colored", cube(), attrs));
  ASSERT_EQ(s.header.metadata.face_attributes.size(), 2u);
  EXPECT_EQ(s.header.metadata.face_attributes[1].name, "stl_attribute");
  EXPECT_EQ(s.header.metadata.face_attributes[1].file_type, ScalarType::UInt16);
  EXPECT_EQ(s.face_attrs[1], (std::vector<double>{0, 0, 0, 0x7C1F, 0, 0, 0, 0, 0, 0, 0, 1}));
}

TEST(StlRead, AsciiCubeWeldsToEightVertices) {
  CollectingSink s = read_bytes(ascii_stl("cube", cube()));
  EXPECT_EQ(s.header.metadata.source_format, "stl-ascii");
  EXPECT_EQ(s.header.metadata.stl_header, "cube");
  EXPECT_FALSE(s.header.face_count.has_value());
  EXPECT_FALSE(s.header.vertex_count.has_value());
  EXPECT_EQ(s.header.precision, Precision::Float32);
  ASSERT_EQ(s.header.metadata.face_attributes.size(), 1u);
  EXPECT_TRUE(test::same_bits(s.positions, kCubePositions));
  EXPECT_EQ(s.faces, kCubeFaces);
  EXPECT_TRUE(test::same_bits(s.face_attrs[0], normals_of(cube())));
}

TEST(StlRead, AsciiLayoutVariants) {
  // Upper case keywords, CRLF, tabs, no solid name, keywords sharing lines, '+' and exponents.
  CollectingSink s = read_bytes(
      "  SOLID\r\n"
      "FACET NORMAL 0 0 +1.0e+00\r\n"
      "\tOUTER LOOP\r\n"
      "\t\tVERTEX 0 0 0\r\n"
      "\t\tVERTEX 1e0 0 0\r\n"
      "\t\tVERTEX 0 1 0\r\n"
      "\tENDLOOP\r\n"
      "ENDFACET\r\n"
      "facet normal 0 0 1 outer loop vertex 1 0 0 vertex 1 1 0 vertex 0 1 0 endloop endfacet\n"
      "ENDSOLID");
  EXPECT_EQ(s.header.metadata.stl_header, "");
  EXPECT_TRUE(test::same_bits(s.positions, {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0}));
  EXPECT_EQ(s.faces, (Faces{{0, 1, 2}, {1, 3, 2}}));
  EXPECT_TRUE(test::same_bits(s.face_attrs[0], {0, 0, 1, 0, 0, 1}));
}

TEST(StlRead, AsciiWithSeveralSolids) {
  std::vector<Tri> c = cube();
  std::vector<Tri> a(c.begin(), c.begin() + 6), b(c.begin() + 6, c.end());
  CollectingSink s = read_bytes(ascii_stl("first", a) + "\n" + ascii_stl("second", b));
  EXPECT_EQ(s.header.metadata.stl_header, "first");
  EXPECT_EQ(s.faces, kCubeFaces);
}

TEST(StlRead, AsciiNumbersAreReadAsFloats) {
  // 0.1 has no exact float: the float nearest to it, not the double, is delivered.
  CollectingSink s = read_bytes(
      "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0.1 0.2 0.3\nvertex 1e-40 0 0\n"
      "vertex 123456789 0 -0\nendloop\nendfacet\nendsolid x\n");
  EXPECT_TRUE(test::same_bits(s.positions, {double(0.1f), double(0.2f), double(0.3f),
                                            double(1e-40f), 0, 0, 123456792.0, 0, -0.0}));
}

TEST(StlRead, BatchesInterleaveAndKeepTheContract) {
  ReadOptions options;
  options.batch_size = 5;
  CollectingSink s = read_bytes(binary_stl("", cube()), options);
  EXPECT_TRUE(test::same_bits(s.positions, kCubePositions));
  EXPECT_EQ(s.faces, kCubeFaces);
  // Triangle 2 fills the first vertex batch with its first corner; triangle 4 fills the first
  // face batch, which first delivers the 3 pending vertices.
  EXPECT_EQ(s.events, (std::vector<std::string>{"v 0 5", "v 5 3", "f 0 5", "f 5 5", "f 10 2"}));
}

/// A strip of n triangles (t, t+1, t+2) over the points (k, k % 2, 0).
std::vector<Tri> strip(int n) {
  std::vector<Tri> r;
  for (int t = 0; t < n; ++t) {
    Tri tri{{0, 0, t % 2 ? -1.0f : 1.0f}, {}};
    for (int c = 0; c < 3; ++c) {
      int k = t + c;
      tri.v[3 * c] = float(k);
      tri.v[3 * c + 1] = float(k % 2);
      tri.v[3 * c + 2] = 0;
    }
    r.push_back(tri);
  }
  return r;
}

TEST(StlRead, LargeFilesCrossChunkAndBufferEnds) {
  // 70000 triangles: more than one 64Ki-record binary chunk; the ascii form is over 4 MiB.
  const int n = 70000;
  TempFile bin("strip.stl"), text("strip_ascii.stl");
  bin.write(binary_stl("strip", strip(n)));
  CollectingSink a, b;
  read_stl(bin.path(), a);
  {
    StlWriteOptions ascii;
    ascii.binary = false;
    StlWriter writer(text.path(), ascii);
    read_stl(bin.path(), writer);
  }
  ASSERT_GT(std::filesystem::file_size(text.path()), uintmax_t(4) << 20);
  read_stl(text.path(), b);
  for (const CollectingSink* s : {&a, &b}) {
    EXPECT_TRUE(s->errors.empty());
    ASSERT_EQ(s->n_vertices(), size_t(n + 2));
    ASSERT_EQ(s->n_faces(), size_t(n));
    bool ok = true;
    for (int k = 0; k < n + 2 && ok; ++k) {
      ok = s->positions[3 * k] == k && s->positions[3 * k + 1] == k % 2;
    }
    for (int t = 0; t < n && ok; ++t) {
      ok = s->faces[t] == std::vector<uint64_t>{uint64_t(t), uint64_t(t + 1), uint64_t(t + 2)};
    }
    EXPECT_TRUE(ok);
  }
  EXPECT_TRUE(test::same_bits(a.face_attrs[0], b.face_attrs[0]));
  EXPECT_EQ(b.header.metadata.stl_header, "strip");
}

TEST(StlRead, ProgressAndCancel) {
  std::vector<double> seen;
  ReadOptions options;
  options.batch_size = 4;
  options.progress = [&](double f) {
    seen.push_back(f);
    return true;
  };
  read_bytes(binary_stl("", cube()), options);
  ASSERT_GE(seen.size(), 3u);
  EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end()));
  EXPECT_EQ(seen.back(), 1.0);

  TempFile file("cancel.stl");
  file.write(ascii_stl("c", cube()));
  options.progress = [](double) { return false; };
  CollectingSink sink;
  EXPECT_THROW(read_stl(file.path(), sink, options), Cancelled);
  EXPECT_EQ(sink.ends, 0);
}

// ---------------------------------------------------------------- errors

TEST(StlErrors, TruncatedBinary) {
  std::string full = binary_stl("", cube());
  std::string cut = full.substr(0, 84 + 5 * 50 + 20);
  EXPECT_EQ(read_error(cut),
            "FILE:byte 334: truncated binary STL: the header announces 12 triangles (684 bytes) "
            "but the file has 354 bytes");
  ReadOptions options;
  options.lenient = true;
  CollectingSink s = read_bytes(cut, options);
  EXPECT_EQ(s.n_faces(), 5u);
  EXPECT_EQ(s.faces, Faces(kCubeFaces.begin(), kCubeFaces.begin() + 5));
  EXPECT_EQ(s.stats.skipped_faces, 7u);
  ASSERT_EQ(s.stats.warnings.size(), 1u);
  EXPECT_NE(s.stats.warnings[0].find("byte 334"), std::string::npos);
  EXPECT_FALSE(s.header.face_count.has_value());
}

TEST(StlErrors, TruncatedBinaryStartingWithSolid) {
  std::string cut = binary_stl("solid thing", cube()).substr(0, 84 + 50 * 2 + 1);
  EXPECT_EQ(read_error(cut),
            "FILE:byte 184: truncated binary STL: the header announces 12 triangles (684 bytes) "
            "but the file has 185 bytes (it starts with \"solid\" but is not text)");
}

TEST(StlErrors, BytesAfterTheLastTriangle) {
  std::string bytes = binary_stl("", cube()) + "xyz";
  EXPECT_EQ(read_error(bytes),
            "FILE:byte 684: binary STL with 3 bytes after the last of the 12 triangles the "
            "header announces");
  ReadOptions options;
  options.lenient = true;
  CollectingSink s = read_bytes(bytes, options);
  EXPECT_EQ(s.faces, kCubeFaces);
  EXPECT_EQ(s.stats.skipped_faces, 0u);
  EXPECT_EQ(s.stats.warnings.size(), 1u);
}

TEST(StlErrors, TooShortForBinary) {
  EXPECT_EQ(read_error("abc"),
            "FILE:byte 3: too short for a binary STL (84 bytes of header and count needed, the "
            "file has 3)");
  EXPECT_EQ(read_error(""),
            "FILE:byte 0: too short for a binary STL (84 bytes of header and count needed, the "
            "file has 0)");
}

TEST(StlErrors, NonFiniteBinaryCoordinates) {
  std::vector<Tri> tris = cube();
  tris[3].v[4] = std::numeric_limits<float>::quiet_NaN();
  tris[7].v[0] = std::numeric_limits<float>::infinity();
  tris[7].v[8] = -std::numeric_limits<float>::infinity();
  tris[9].n[0] = std::numeric_limits<float>::quiet_NaN();  // a NaN normal is kept as it is
  std::string bytes = binary_stl("", tris);
  EXPECT_EQ(read_error(bytes), "FILE:byte 234: triangle 3 has a NaN or infinite vertex coordinate");
  ReadOptions options;
  options.lenient = true;
  CollectingSink s = read_bytes(bytes, options);
  EXPECT_EQ(s.n_faces(), 10u);
  EXPECT_EQ(s.n_vertices(), 8u);
  EXPECT_EQ(s.stats.skipped_faces, 2u);
  EXPECT_EQ(s.stats.skipped_vertices, 3u);
  EXPECT_TRUE(std::isnan(s.face_attrs[0][3 * 7]));  // triangle 9 is the 8th delivered
}

std::string facet(const std::string& body) {
  return "solid s\nfacet normal 0 0 1\nouter loop\n" + body + "endloop\nendfacet\nendsolid s\n";
}
const char* kVerts = "vertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n";

TEST(StlErrors, AsciiSyntax) {
  EXPECT_EQ(read_error("solid s\nfacet normal 0 0 1\nouter lop\n"),
            "FILE:line 3: expected \"loop\", found \"lop\" at column 7");
  EXPECT_EQ(read_error("solid s\nfacet 0 0 1\n"),
            "FILE:line 2: expected \"normal\", found \"0\" at column 7");
  EXPECT_EQ(read_error("solid s\n  facets\n"),
            "FILE:line 2: expected \"facet\" or \"endsolid\", found \"facets\" at column 3");
  EXPECT_EQ(read_error(facet("vertex 0 0 0\nvertex 1.0x 0 0\nvertex 0 1 0\n")),
            "FILE:line 5: malformed number \"1.0x\" at column 8");
  EXPECT_EQ(read_error(facet("vertex 0 0 0\nvertex 1 0 0\nvertex 0 1 1e39\n")),
            "FILE:line 6: number out of the float range \"1e39\" at column 12");
  EXPECT_EQ(read_error(facet("vertex 0 0 0\nvertex 1 0 0\nvertex 0 1\n")),
            "FILE:line 7: malformed number \"endloop\" at column 1");
  EXPECT_EQ(read_error(facet("vertex 0 0 0\nvertex 1 0 0\nvert 0 1 0\n")),
            "FILE:line 6: expected \"vertex\" or \"endloop\", found \"vert\" at column 1");
  EXPECT_EQ(read_error("solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n"),
            "FILE:line 4: expected \"vertex\" or \"endloop\", found the end of the file");
  EXPECT_EQ(read_error(facet(kVerts) + "solid t\nendsolid t\nfacet\n"),
            "FILE:line 12: expected \"solid\" or the end of the file, found \"facet\" at column 1");
  // Syntax errors are fatal under lenient too.
  EXPECT_EQ(read_error("solid s\nfacet normal 0 0 1\nouter lop\n", true),
            "FILE:line 3: expected \"loop\", found \"lop\" at column 7");
}

TEST(StlErrors, AsciiMissingEndsolid) {
  std::string text =
      "solid s\nfacet normal 0 0 1\nouter loop\n" + std::string(kVerts) + "endloop\nendfacet\n";
  EXPECT_EQ(read_error(text), "FILE:line 8: missing \"endsolid\" at the end of the file");
  ReadOptions options;
  options.lenient = true;
  CollectingSink s = read_bytes(text, options);
  EXPECT_EQ(s.n_faces(), 1u);
  EXPECT_EQ(s.stats.warnings.size(), 1u);
}

TEST(StlErrors, AsciiFacetWithoutThreeVertices) {
  std::string text = facet(std::string(kVerts) + "vertex 1 1 0\n");
  EXPECT_EQ(read_error(text), "FILE:line 2: facet with 4 vertices (3 needed)");
  ReadOptions options;
  options.lenient = true;
  CollectingSink s = read_bytes(text + facet(kVerts), options);
  EXPECT_EQ(s.n_faces(), 1u);
  EXPECT_EQ(s.stats.skipped_faces, 1u);
}

TEST(StlErrors, AsciiNonFiniteCoordinates) {
  std::string text = facet("vertex 0 0 0\nvertex nan 0 0\nvertex 0 1 inf\n");
  EXPECT_EQ(read_error(text), "FILE:line 2: facet with a NaN or infinite vertex coordinate");
  ReadOptions options;
  options.lenient = true;
  CollectingSink s = read_bytes(text + facet(kVerts), options);
  EXPECT_EQ(s.faces, (Faces{{0, 1, 2}}));
  EXPECT_EQ(s.stats.skipped_faces, 1u);
  EXPECT_EQ(s.stats.skipped_vertices, 2u);
}

TEST(StlErrors, MissingFileAndBadOptions) {
  CollectingSink sink;
  auto missing = std::filesystem::temp_directory_path() / "meshpipe_no_such_file_4711.stl";
  EXPECT_THROW(read_stl(missing.string(), sink), IoError);
  ReadOptions options;
  options.batch_size = 0;
  EXPECT_THROW(read_stl(missing.string(), sink, options), InvalidArgument);
}

// ---------------------------------------------------------------- writer

/// Reads `in`, writes it with `options`, returns the written bytes; `first` and `second` get
/// the streams read from `in` and from the written file.
std::string write_and_reread(const std::string& in_bytes, const StlWriteOptions& options,
                             CollectingSink& first, CollectingSink& second) {
  TempFile in("in.stl"), out("out.stl");
  in.write(in_bytes);
  read_stl(in.path(), first);
  StlWriter writer(out.path(), options);
  read_stl(in.path(), writer);
  EXPECT_TRUE(writer.dropped_attributes().empty());
  EXPECT_EQ(writer.triangulated_faces(), 0u);
  read_stl(out.path(), second);
  return out.read();
}

TEST(StlWrite, BinaryRoundTripIsByteExact) {
  std::vector<uint16_t> attrs = {1, 2, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0xFFFF};
  std::vector<Tri> tris = cube();
  tris[5].v[2] = 0.1f;
  tris[6].v[0] = -0.0f;
  tris[7].n = {0.3f, 1e-42f, 3.4e38f};
  std::string bytes = binary_stl("solid-looking header", tris, attrs);
  CollectingSink first, second;
  std::string written = write_and_reread(bytes, {}, first, second);
  EXPECT_EQ(test::stream_difference(first, second), "");
  EXPECT_TRUE(written == bytes);
}

TEST(StlWrite, AsciiRoundTripIsExact) {
  std::vector<Tri> tris = cube();
  tris[0].v[0] = 0.1f;
  tris[1].v[4] = 1e-40f;  // subnormal
  tris[2].v[8] = -3.4028235e38f;
  tris[3].v[3] = -0.0f;
  tris[4].n = {0.57735026f, 0.57735026f, 0.57735026f};
  std::string text = ascii_stl("scan 17", tris);
  CollectingSink first, second;
  StlWriteOptions options;
  options.binary = false;
  std::string written = write_and_reread(text, options, first, second);
  EXPECT_EQ(test::stream_difference(first, second), "");
  EXPECT_EQ(written.rfind("solid scan 17\n  facet normal 0e+00 0e+00 -1e+00\n    outer loop\n"
                          "      vertex 1e-01 0e+00 0e+00\n",
                          0),
            0u)
      << written;
  EXPECT_EQ(written.substr(written.size() - 17), "endsolid scan 17\n");
}

TEST(StlWrite, BinaryToAsciiAndBack) {
  std::vector<Tri> tris = cube();
  tris[0].v[0] = 0.1f;
  std::string bytes = binary_stl("cube", tris);
  CollectingSink first, as_ascii, back;
  StlWriteOptions ascii;
  ascii.binary = false;
  TempFile mid("mid.stl"), out("out.stl");
  {
    TempFile in("in.stl");
    in.write(bytes);
    StlWriter writer(mid.path(), ascii);
    read_stl(in.path(), writer);
  }
  read_stl(mid.path(), as_ascii);
  EXPECT_EQ(as_ascii.header.metadata.stl_header, "cube");
  StlWriter writer(out.path());
  read_stl(mid.path(), writer);
  EXPECT_TRUE(out.read() == bytes);
}

TEST(StlWrite, PolygonsAreFanTriangulatedAndNormalsComputed) {
  CollectingSink m;
  m.header.metadata.vertex_attributes = {{"color", 3, ScalarType::UInt8, {}}};
  m.header.metadata.corner_attributes = {{"texcoord", 2, ScalarType::Float32, {}}};
  m.positions = {0, 0, 0, 2, 0, 0, 2, 2, 0, 0, 2, 0, -1, 1, 0, 0, 0, 0};
  m.vertex_attrs = {std::vector<double>(18, 0.5)};
  m.faces = {{0, 1, 2, 3}, {0, 1}, {0, 1, 2, 3, 4}, {0, 2, 1}, {0, 5, 1}};
  m.corner_attrs = {std::vector<double>(2 * 17, 0.25)};
  TempFile out("poly.stl");
  StlWriter writer(out.path());
  test::replay(m, writer);
  EXPECT_EQ(writer.triangles_written(), 2u + 3u + 1u + 1u);
  EXPECT_EQ(writer.triangulated_faces(), 2u);
  EXPECT_EQ(writer.skipped_faces(), 1u);
  EXPECT_EQ(writer.dropped_attributes(),
            (std::vector<std::string>{"vertex:color", "corner:texcoord"}));
  std::string bytes = out.read();
  ASSERT_EQ(bytes.size(), 84u + 7 * 50);
  EXPECT_EQ(bytes.substr(0, 9), std::string("MeshPipe\0", 9));

  CollectingSink back;
  ReadOptions no_weld;
  no_weld.weld_stl = false;
  read_stl(out.path(), back, no_weld);
  // Fan (c0, ci, ci+1) of each polygon.
  const std::vector<uint64_t> corners = {0, 1, 2, 0, 2, 3, 0, 1, 2, 0, 2,
                                         3, 0, 3, 4, 0, 2, 1, 0, 5, 1};
  std::vector<double> expected;
  for (uint64_t c : corners)
    expected.insert(expected.end(), &m.positions[3 * c], &m.positions[3 * c + 3]);
  EXPECT_TRUE(test::same_bits(back.positions, expected));
  EXPECT_TRUE(test::same_bits(back.face_attrs[0], {0, 0, 1,  0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1,  //
                                                   0, 0, -1,                                      //
                                                   0, 0, 0}));  // degenerate: no normal
}

TEST(StlWrite, FaceBeforeItsVerticesIsRejected) {
  CollectingSink m;
  m.positions = {0, 0, 0, 1, 0, 0};
  m.faces = {{0, 1, 2}};
  TempFile out("bad.stl");
  StlWriter writer(out.path());
  EXPECT_THROW(test::replay(m, writer), InvalidArgument);
}

TEST(StlWrite, UnwritableFileIsAnIoError) {
  CollectingSink m;
  StlWriter writer(
      (std::filesystem::temp_directory_path() / "no_such_dir_4711" / "x.stl").string());
  EXPECT_THROW(test::replay(m, writer), IoError);
}

}  // namespace
}  // namespace meshpipe
