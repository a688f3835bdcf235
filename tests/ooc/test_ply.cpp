// Tests of the PLY reader and writer (ooc/io/ply_io.h).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/mesh_builder.h"
#include "ooc/io/ply_io.h"
#include "ooc/stream_test_util.h"

namespace meshpipe {
namespace {

using test::CollectingSink;
using test::stream_difference;
using test::TempFile;

// ---------------------------------------------------------------------------- helpers

CollectingSink read_file(const std::string& path, const ReadOptions& options = {}) {
  CollectingSink sink;
  const ReadStats stats = read_ply(path, sink, options);
  EXPECT_TRUE(sink.errors.empty()) << sink.errors.front();
  EXPECT_EQ(sink.begins, 1);
  EXPECT_EQ(sink.ends, 1);
  EXPECT_EQ(stats.vertices, sink.n_vertices());
  EXPECT_EQ(stats.faces, sink.n_faces());
  return sink;
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

/// The message of the FormatError reading `path` throws (fails the test if none).
std::string format_error(const std::string& path, const ReadOptions& options = {}) {
  CollectingSink sink;
  try {
    read_ply(path, sink, options);
  } catch (const FormatError& e) {
    EXPECT_EQ(e.file(), path);
    return e.what();
  }
  ADD_FAILURE() << "no FormatError reading " << path;
  return "";
}

/// Binary PLY data built value by value.
class Bytes {
 public:
  explicit Bytes(bool big_endian) : big_(big_endian) {}
  template <class T>
  Bytes& put(T v) {
    unsigned char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    const uint16_t one = 1;
    const bool host_little = *reinterpret_cast<const unsigned char*>(&one) == 1;
    if (big_ == host_little) std::reverse(b, b + sizeof(T));
    data.append(reinterpret_cast<const char*>(b), sizeof(T));
    return *this;
  }
  std::string data;

 private:
  bool big_;
};

/// Stream what `src` recorded into `dst`, in batches of `batch`.
void replay(const CollectingSink& src, MeshSink& dst, size_t batch) {
  StreamHeader h = src.header;
  h.vertex_count = src.n_vertices();
  h.face_count = src.n_faces();
  dst.begin(h);
  const FileMetadata& m = h.metadata;
  for (size_t first = 0; first < src.n_vertices(); first += batch) {
    VertexBatch b;
    b.first = first;
    b.count = std::min(batch, src.n_vertices() - first);
    b.positions = src.positions.data() + 3 * first;
    for (size_t a = 0; a < m.vertex_attributes.size(); ++a) {
      b.attributes.push_back(src.vertex_attrs[a].data() +
                             m.vertex_attributes[a].components * first);
    }
    dst.vertices(b);
  }
  for (size_t first = 0; first < src.n_faces(); first += batch) {
    FaceBatch b;
    b.first = first;
    b.count = std::min(batch, src.n_faces() - first);
    std::vector<uint64_t> offsets{0}, indices;
    for (size_t f = first; f < first + b.count; ++f) {
      indices.insert(indices.end(), src.faces[f].begin(), src.faces[f].end());
      offsets.push_back(indices.size());
    }
    b.offsets = offsets.data();
    b.indices = indices.data();
    for (size_t a = 0; a < m.face_attributes.size(); ++a) {
      b.attributes.push_back(src.face_attrs[a].data() + m.face_attributes[a].components * first);
    }
    for (size_t a = 0; a < m.corner_attributes.size(); ++a) {
      const size_t corner = std::accumulate(src.faces.begin(), src.faces.begin() + first, size_t(0),
                                            [](size_t s, const auto& f) { return s + f.size(); });
      b.corner_attributes.push_back(src.corner_attrs[a].data() +
                                    m.corner_attributes[a].components * corner);
    }
    dst.faces(b);
  }
  dst.end(src.stats);
}

void write_file(const CollectingSink& src, const std::string& path, PlyWriteOptions options = {},
                size_t batch = 1000) {
  PlyWriter writer(path, options);
  replay(src, writer, batch);
}

AttributeSpec spec(const std::string& name, int comps, ScalarType type,
                   std::vector<std::string> names, double normalize = 0) {
  AttributeSpec s;
  s.name = name;
  s.components = comps;
  s.file_type = type;
  s.file_names = std::move(names);
  s.normalize = normalize;
  return s;
}

/// A scan-like stream with every kind of attribute, values exact for their file types.
CollectingSink synthetic(Precision precision, size_t nv = 57, size_t nf = 91) {
  CollectingSink s;
  std::mt19937_64 rng(1234);
  std::uniform_real_distribution<double> coord(-1e3, 1e3), unit(-1, 1);
  auto pick = [&](int lo, int hi) {
    return double(std::uniform_int_distribution<int>(lo, hi)(rng));
  };
  FileMetadata& m = s.header.metadata;
  s.header.precision = precision;
  m.comments = {"synthetic scan", "  indented comment", ""};
  m.obj_info = {"generator test_ply"};
  m.vertex_attributes = {
      spec("normal", 3, ScalarType::Float32, {"nx", "ny", "nz"}),
      spec("color", 4, ScalarType::UInt8, {"red", "green", "blue", "alpha"}, 255),
      spec("quality", 1, ScalarType::Float32, {"quality"}),
      spec("confidence", 1, ScalarType::Float64, {"confidence"}),
      spec("intensity", 1, ScalarType::UInt16, {"intensity"}),
      spec("flags", 1, ScalarType::Int8, {"flags"}),
      spec("segment", 1, ScalarType::Int16, {"segment"}),
      spec("label", 1, ScalarType::Int32, {"label"}),
      spec("id", 1, ScalarType::UInt32, {"id"}),
      spec("texcoord", 2, ScalarType::Float32, {"s", "t"}),
  };
  m.face_attributes = {
      spec("color", 3, ScalarType::UInt8, {"red", "green", "blue"}, 255),
      spec("material", 1, ScalarType::Int32, {"material"}),
  };
  s.vertex_attrs.assign(m.vertex_attributes.size(), {});
  s.face_attrs.assign(m.face_attributes.size(), {});
  auto f32 = [](double v) { return double(float(v)); };
  for (size_t i = 0; i < nv; ++i) {
    for (int c = 0; c < 3; ++c) {
      const double v = coord(rng);
      s.positions.push_back(precision == Precision::Float32 ? f32(v) : v);
    }
    for (int c = 0; c < 3; ++c) s.vertex_attrs[0].push_back(f32(unit(rng)));
    for (int c = 0; c < 4; ++c) s.vertex_attrs[1].push_back(pick(0, 255) / 255.0);
    s.vertex_attrs[2].push_back(f32(unit(rng) * 1e-4));
    s.vertex_attrs[3].push_back(unit(rng) / 3);
    s.vertex_attrs[4].push_back(pick(0, 65535));
    s.vertex_attrs[5].push_back(pick(-128, 127));
    s.vertex_attrs[6].push_back(pick(-32768, 32767));
    s.vertex_attrs[7].push_back(pick(-2000000000, 2000000000));
    s.vertex_attrs[8].push_back(double(uint32_t(rng())));
    for (int c = 0; c < 2; ++c) s.vertex_attrs[9].push_back(f32(unit(rng)));
  }
  for (size_t f = 0; f < nf; ++f) {
    const size_t n = std::min<size_t>(nv, f % 7 == 0 ? 4 : (f % 11 == 0 ? 6 : 3));
    std::vector<uint64_t> face;
    while (face.size() < n) {
      const uint64_t v = rng() % nv;
      if (std::find(face.begin(), face.end(), v) == face.end()) face.push_back(v);
    }
    s.faces.push_back(face);
    for (int c = 0; c < 3; ++c) s.face_attrs[0].push_back(pick(0, 255) / 255.0);
    s.face_attrs[1].push_back(pick(-5, 100));
  }
  return s;
}

/// `a` with the source format of `b` (to compare streams of different encodings).
CollectingSink with_source_format(CollectingSink a, const CollectingSink& b) {
  a.header.metadata.source_format = b.header.metadata.source_format;
  return a;
}

const char* kTinyHeader =
    "ply\n"
    "format ascii 1.0\n"
    "comment made by hand\n"
    "comment   second comment, spaces kept\n"
    "obj_info scanner XYZ-1\n"
    "element vertex 4\n"
    "property float x\n"
    "property float y\n"
    "property float z\n"
    "property float nx\n"
    "property float ny\n"
    "property float nz\n"
    "property uchar red\n"
    "property uchar green\n"
    "property uchar blue\n"
    "property float quality\n"
    "element face 2\n"
    "property list uchar int vertex_indices\n"
    "property uchar red\n"
    "property uchar green\n"
    "property uchar blue\n"
    "property int material\n"
    "end_header\n";  // 23 lines

// ---------------------------------------------------------------------------- reading

TEST(PlyRead, TinyAsciiFileExactValues) {
  TempFile file("tiny.ply");
  file.write(std::string(kTinyHeader) +
             "0 0 0 0 0 1 255 0 0 0.5\n"
             "1.5 0 0 0 0 1 0 255 0 0.25\n"
             "1 -2.25 1e3 0 0.6 0.8 0 0 255 1e-3\n"
             "0 1 0.1 0 0 -1 10 20 30 -7\n"
             "3 0 1 2 200 100 50 3\n"
             "4 0 1 2 3 0 0 0 -1\n");
  const CollectingSink s = read_file(file.path());
  const StreamHeader& h = s.header;
  EXPECT_EQ(h.source, file.path());
  EXPECT_EQ(h.vertex_count, 4u);
  EXPECT_EQ(h.face_count, 2u);
  EXPECT_EQ(h.precision, Precision::Float32);
  const FileMetadata& m = h.metadata;
  EXPECT_EQ(m.source_format, "ply-ascii");
  EXPECT_EQ(m.comments,
            (std::vector<std::string>{"made by hand", "  second comment, spaces kept"}));
  EXPECT_EQ(m.obj_info, (std::vector<std::string>{"scanner XYZ-1"}));
  EXPECT_EQ(m.face_count_type, ScalarType::UInt8);
  EXPECT_EQ(m.face_index_type, ScalarType::Int32);

  ASSERT_EQ(m.vertex_attributes.size(), 3u);
  EXPECT_EQ(m.vertex_attributes[0].name, "normal");
  EXPECT_EQ(m.vertex_attributes[0].components, 3);
  EXPECT_EQ(m.vertex_attributes[0].file_type, ScalarType::Float32);
  EXPECT_EQ(m.vertex_attributes[0].file_names, (std::vector<std::string>{"nx", "ny", "nz"}));
  EXPECT_EQ(m.vertex_attributes[0].normalize, 0.0);
  EXPECT_EQ(m.vertex_attributes[1].name, "color");
  EXPECT_EQ(m.vertex_attributes[1].components, 3);
  EXPECT_EQ(m.vertex_attributes[1].file_type, ScalarType::UInt8);
  EXPECT_EQ(m.vertex_attributes[1].file_names, (std::vector<std::string>{"red", "green", "blue"}));
  EXPECT_EQ(m.vertex_attributes[1].normalize, 255.0);
  EXPECT_EQ(m.vertex_attributes[2].name, "quality");
  EXPECT_EQ(m.vertex_attributes[2].components, 1);
  EXPECT_EQ(m.vertex_attributes[2].file_names, (std::vector<std::string>{"quality"}));
  ASSERT_EQ(m.face_attributes.size(), 2u);
  EXPECT_EQ(m.face_attributes[0].name, "color");
  EXPECT_EQ(m.face_attributes[0].normalize, 255.0);
  EXPECT_EQ(m.face_attributes[1].name, "material");
  EXPECT_EQ(m.face_attributes[1].file_type, ScalarType::Int32);

  EXPECT_EQ(s.positions,
            (std::vector<double>{0, 0, 0, 1.5, 0, 0, 1, -2.25, 1000, 0, 1, double(0.1f)}));
  EXPECT_EQ(s.vertex_attrs[0],
            (std::vector<double>{0, 0, 1, 0, 0, 1, 0, double(0.6f), double(0.8f), 0, 0, -1}));
  EXPECT_EQ(s.vertex_attrs[1],
            (std::vector<double>{1, 0, 0, 0, 1, 0, 0, 0, 1, 10 / 255.0, 20 / 255.0, 30 / 255.0}));
  EXPECT_EQ(s.vertex_attrs[2], (std::vector<double>{0.5, 0.25, double(1e-3f), -7}));
  EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{{0, 1, 2}, {0, 1, 2, 3}}));
  EXPECT_EQ(s.face_attrs[0], (std::vector<double>{200 / 255.0, 100 / 255.0, 50 / 255.0, 0, 0, 0}));
  EXPECT_EQ(s.face_attrs[1], (std::vector<double>{3, -1}));
  EXPECT_EQ(s.stats.skipped_faces, 0u);
  EXPECT_TRUE(s.stats.warnings.empty());
  EXPECT_GT(s.stats.bytes, 0u);
}

TEST(PlyRead, CrLfLineEndingsAndDoublePrecision) {
  TempFile file("crlf.ply");
  file.write(
      "ply\r\nformat ascii 1.0\r\nelement vertex 3\r\nproperty double x\r\nproperty double y\r\n"
      "property double z\r\nelement face 1\r\nproperty list uchar uint vertex_index\r\n"
      "end_header\r\n0.1 0.2 0.3\r\n4000000.123456789 -5 6\r\n\t1  2   3 \r\n3 0 1 2\r\n");
  const CollectingSink s = read_file(file.path());
  EXPECT_EQ(s.header.precision, Precision::Float64);
  EXPECT_EQ(s.header.metadata.face_index_type, ScalarType::UInt32);
  EXPECT_EQ(s.positions, (std::vector<double>{0.1, 0.2, 0.3, 4000000.123456789, -5, 6, 1, 2, 3}));
  EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{{0, 1, 2}}));
}

// One property per type spelling; row 0 holds the minima, row 1 the maxima.
const char* kTypeNames[16] = {"char",   "int8",    "uchar",  "uint8",  "short", "int16",
                              "ushort", "uint16",  "int",    "int32",  "uint",  "uint32",
                              "float",  "float32", "double", "float64"};
const ScalarType kTypes[16] = {
    ScalarType::Int8,    ScalarType::Int8,    ScalarType::UInt8,   ScalarType::UInt8,
    ScalarType::Int16,   ScalarType::Int16,   ScalarType::UInt16,  ScalarType::UInt16,
    ScalarType::Int32,   ScalarType::Int32,   ScalarType::UInt32,  ScalarType::UInt32,
    ScalarType::Float32, ScalarType::Float32, ScalarType::Float64, ScalarType::Float64};

std::string types_header(const char* format) {
  std::string h = std::string("ply\nformat ") + format +
                  " 1.0\nelement vertex 2\nproperty float x\nproperty float32 y\n"
                  "property float64 z\n";
  for (const char* t : kTypeNames) h += std::string("property ") + t + " v_" + t + "\n";
  return h + "element face 0\nproperty list uint8 int32 vertex_indices\nend_header\n";
}

const double kMin[16] = {-128,
                         -128,
                         0,
                         0,
                         -32768,
                         -32768,
                         0,
                         0,
                         -2147483648.0,
                         -2147483648.0,
                         0,
                         0,
                         -3.5,
                         double(std::numeric_limits<float>::min()),
                         -std::numeric_limits<double>::max(),
                         std::numeric_limits<double>::denorm_min()};
const double kMax[16] = {127,
                         127,
                         255,
                         255,
                         32767,
                         32767,
                         65535,
                         65535,
                         2147483647.0,
                         2147483647.0,
                         4294967295.0,
                         4294967295.0,
                         double(std::numeric_limits<float>::max()),
                         double(0.1f),
                         0.1,
                         1e308};

std::string types_binary(bool big) {
  Bytes b(big);
  for (const double* row : {kMin, kMax}) {
    b.put(1.0f).put(2.0f).put(3.0);
    for (int i = 0; i < 16; ++i) {
      switch (kTypes[i]) {
        case ScalarType::Int8:
          b.put(int8_t(row[i]));
          break;
        case ScalarType::UInt8:
          b.put(uint8_t(row[i]));
          break;
        case ScalarType::Int16:
          b.put(int16_t(row[i]));
          break;
        case ScalarType::UInt16:
          b.put(uint16_t(row[i]));
          break;
        case ScalarType::Int32:
          b.put(int32_t(row[i]));
          break;
        case ScalarType::UInt32:
          b.put(uint32_t(row[i]));
          break;
        case ScalarType::Float32:
          b.put(float(row[i]));
          break;
        case ScalarType::Float64:
          b.put(double(row[i]));
          break;
      }
    }
  }
  return b.data;
}

void expect_type_values(const CollectingSink& s) {
  const auto& attrs = s.header.metadata.vertex_attributes;
  ASSERT_EQ(attrs.size(), 16u);
  EXPECT_EQ(s.header.precision, Precision::Float32);
  EXPECT_EQ(s.positions, (std::vector<double>{1, 2, 3, 1, 2, 3}));
  for (int i = 0; i < 16; ++i) {
    SCOPED_TRACE(kTypeNames[i]);
    EXPECT_EQ(attrs[i].name, std::string("v_") + kTypeNames[i]);
    EXPECT_EQ(attrs[i].components, 1);
    EXPECT_EQ(attrs[i].file_type, kTypes[i]);
    EXPECT_EQ(s.vertex_attrs[i], (std::vector<double>{kMin[i], kMax[i]}));
  }
}

TEST(PlyRead, EveryScalarTypeByBothSpellingsAscii) {
  TempFile file("types.ply");
  file.write(types_header("ascii") +
             "1 2 3 -128 -128 0 0 -32768 -32768 0 0 -2147483648 -2147483648 0 0 -3.5 "
             "1.17549435e-38 -1.7976931348623157e308 4.9e-324\n"
             "1 2 3 127 +127 255 255.0 32767 32767 65535 65535 2147483647 2147483647 4294967295 "
             "4.294967295e9 3.4028235e38 0.1 0.1 1e308\n");
  expect_type_values(read_file(file.path()));
}

TEST(PlyRead, EveryScalarTypeBinaryBothEndiannessesGiveIdenticalStreams) {
  TempFile le("types_le.ply"), be("types_be.ply"), ascii("types_ascii.ply");
  le.write(types_header("binary_little_endian") + types_binary(false));
  be.write(types_header("binary_big_endian") + types_binary(true));
  ascii.write(types_header("ascii") +
              "1 2 3 -128 -128 0 0 -32768 -32768 0 0 -2147483648 -2147483648 0 0 -3.5 "
              "1.17549435e-38 -1.7976931348623157e308 4.9e-324\n"
              "1 2 3 127 127 255 255 32767 32767 65535 65535 2147483647 2147483647 4294967295 "
              "4294967295 3.4028235e38 0.1 0.1 1e308\n");
  const CollectingSink a = read_file(le.path()), b = read_file(be.path()),
                       c = read_file(ascii.path());
  EXPECT_EQ(a.header.metadata.source_format, "ply-binary-le");
  EXPECT_EQ(b.header.metadata.source_format, "ply-binary-be");
  expect_type_values(a);
  expect_type_values(b);
  EXPECT_EQ(stream_difference(a, with_source_format(b, a)), "");
  EXPECT_EQ(stream_difference(a, with_source_format(c, a)), "");
}

TEST(PlyRead, AllThreeEncodingsOfAMeshGiveIdenticalStreams) {
  const CollectingSink src = synthetic(Precision::Float32);
  TempFile le("enc_le.ply"), be("enc_be.ply"), ascii("enc_ascii.ply");
  write_file(src, le.path(), {PlyFormat::BinaryLittleEndian});
  write_file(src, be.path(), {PlyFormat::BinaryBigEndian});
  write_file(src, ascii.path(), {PlyFormat::Ascii});
  EXPECT_NE(le.read(), be.read());
  const CollectingSink a = read_file(le.path()), b = read_file(be.path()),
                       c = read_file(ascii.path());
  EXPECT_EQ(stream_difference(a, with_source_format(src, a)), "");
  EXPECT_EQ(stream_difference(a, with_source_format(b, a)), "");
  EXPECT_EQ(stream_difference(a, with_source_format(c, a)), "");
  EXPECT_EQ(a.header.metadata.comments, src.header.metadata.comments);
  EXPECT_EQ(a.header.metadata.obj_info, src.header.metadata.obj_info);
}

TEST(PlyRead, AttributeGroupingRules) {
  TempFile file("groups.ply");
  file.write(
      "ply\nformat ascii 1.0\nelement vertex 2\n"
      "property float x\nproperty float y\nproperty float z\n"
      "property float nx\nproperty float ny\nproperty double nz\n"  // mixed types: no group
      "property ushort red\nproperty ushort green\nproperty ushort blue\n"
      "property float alpha\n"  // other type than the color: its own scalar
      "property float u\nproperty float v\n"
      "property list uchar int neighbours\n"
      "property float confidence\n"
      "element face 2\n"
      "property list uchar int vertex_index\n"
      "property uchar diffuse_red\nproperty uchar diffuse_green\nproperty uchar diffuse_blue\n"
      "property uchar diffuse_alpha\nproperty list uchar float texcoord\n"
      "property float nx\nproperty float ny\nproperty float nz\n"
      "end_header\n"
      "0 0 0 1 0 0 65535 0 32768 0.5 0.25 0.75 2 7 8 0.9\n"
      "1 0 0 0 1 0 0 65535 0 1 0 1 0 0.8\n"
      "3 0 1 1 255 0 51 255 6 0 0 1 0 0 1 0 0 1\n"
      "2 0 1 1 2 3 4 0 1 0 0\n");
  const CollectingSink s = read_file(file.path());
  const auto& va = s.header.metadata.vertex_attributes;
  ASSERT_EQ(va.size(), 7u);
  const char* names[] = {"nx", "ny", "nz", "color", "alpha", "texcoord", "confidence"};
  const int comps[] = {1, 1, 1, 3, 1, 2, 1};
  for (int i = 0; i < 7; ++i) {
    EXPECT_EQ(va[i].name, names[i]);
    EXPECT_EQ(va[i].components, comps[i]);
  }
  EXPECT_EQ(va[2].file_type, ScalarType::Float64);
  EXPECT_EQ(va[3].normalize, 65535.0);
  EXPECT_EQ(va[3].file_type, ScalarType::UInt16);
  EXPECT_EQ(va[4].normalize, 0.0);
  EXPECT_EQ(va[5].file_names, (std::vector<std::string>{"u", "v"}));
  EXPECT_EQ(s.vertex_attrs[3], (std::vector<double>{1, 0, 32768 / 65535.0, 0, 1, 0}));
  EXPECT_EQ(s.vertex_attrs[5], (std::vector<double>{0.25, 0.75, 0, 1}));
  EXPECT_EQ(s.vertex_attrs[6], (std::vector<double>{double(0.9f), double(0.8f)}));

  const auto& fa = s.header.metadata.face_attributes;
  ASSERT_EQ(fa.size(), 2u);
  EXPECT_EQ(fa[0].name, "color");
  EXPECT_EQ(fa[0].components, 4);
  EXPECT_EQ(fa[0].file_names, (std::vector<std::string>{"diffuse_red", "diffuse_green",
                                                        "diffuse_blue", "diffuse_alpha"}));
  EXPECT_EQ(fa[1].name, "normal");
  EXPECT_EQ(s.face_attrs[0], (std::vector<double>{1, 0, 51 / 255.0, 1}));
  EXPECT_EQ(s.face_attrs[1], (std::vector<double>{0, 0, 1}));
  // The 2-vertex face is skipped and reported; the list properties are skipped with warnings.
  EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{{0, 1, 1}}));
  EXPECT_EQ(s.stats.skipped_faces, 1u);
  std::string warnings;
  for (const auto& w : s.stats.warnings) warnings += w + "\n";
  EXPECT_NE(warnings.find("neighbours"), std::string::npos) << warnings;
  EXPECT_NE(warnings.find("texcoord"), std::string::npos) << warnings;
  EXPECT_NE(warnings.find("fewer than 3"), std::string::npos) << warnings;
}

const char* kStripHeader =
    "element vertex 10\nproperty float x\nproperty float y\nproperty float z\n"
    "element face 1\nproperty list uchar int vertex_indices\n";

TEST(PlyRead, TristripsExpandWithRestartsAndAlternatingOrientationAscii) {
  TempFile file("strips.ply");
  std::string text = std::string("ply\nformat ascii 1.0\n") + kStripHeader +
                     "element tristrips 2\nproperty list int int vertex_indices\nend_header\n";
  for (int i = 0; i < 10; ++i) text += std::to_string(i) + " 0 0\n";
  text += "3 9 8 7\n";
  text += "8 0 1 2 3 -1 4 5 6\n";
  text += "7 5 6 7 7 8 9 9\n";  // 7 repeated: two degenerate triangles, parity kept
  file.write(text);
  const CollectingSink s = read_file(file.path());
  EXPECT_FALSE(s.header.face_count.has_value());
  EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{
                         {9, 8, 7}, {0, 1, 2}, {2, 1, 3}, {4, 5, 6}, {5, 6, 7}, {8, 7, 9}}));
  EXPECT_EQ(s.stats.tristrips, 2u);
  EXPECT_EQ(s.stats.skipped_faces, 0u);
}

TEST(PlyRead, TristripsBinaryUnsignedRestartGivesTheSameTriangles) {
  for (bool big : {false, true}) {
    TempFile file("strips_bin.ply");
    Bytes b(big);
    for (int i = 0; i < 10; ++i) b.put(float(i)).put(0.0f).put(0.0f);
    b.put(uint8_t(3)).put(int32_t(9)).put(int32_t(8)).put(int32_t(7));
    b.put(uint8_t(8));
    for (uint32_t v : {0u, 1u, 2u, 3u, 0xffffffffu, 4u, 5u, 6u}) b.put(v);
    b.put(uint8_t(7));
    for (uint32_t v : {5u, 6u, 7u, 7u, 8u, 9u, 9u}) b.put(v);
    file.write(std::string("ply\nformat ") + (big ? "binary_big_endian" : "binary_little_endian") +
               " 1.0\n" + kStripHeader +
               "element tristrips 2\nproperty list uchar uint vertex_indices\nend_header\n" +
               b.data);
    const CollectingSink s = read_file(file.path(), [] {
      ReadOptions o;
      o.batch_size = 2;
      return o;
    }());
    EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{
                           {9, 8, 7}, {0, 1, 2}, {2, 1, 3}, {4, 5, 6}, {5, 6, 7}, {8, 7, 9}}));
    EXPECT_EQ(s.stats.tristrips, 2u);
  }
}

TEST(PlyRead, UnknownElementsAreSkippedBinary) {
  for (bool big : {false, true}) {
    Bytes b(big);
    for (int i = 0; i < 3; ++i) b.put(float(i)).put(float(i * 2)).put(-1.0f);
    // material: uchar r, list uchar float coeffs, double shininess
    b.put(uint8_t(7)).put(uint8_t(2)).put(1.0f).put(2.0f).put(0.5);
    b.put(uint8_t(8)).put(uint8_t(0)).put(0.25);
    b.put(uint8_t(3)).put(int32_t(2)).put(int32_t(1)).put(int32_t(0));
    b.put(1.0f).put(2.0f);  // camera
    TempFile file("unknown.ply");
    file.write(std::string("ply\nformat ") + (big ? "binary_big_endian" : "binary_little_endian") +
               " 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
               "element material 2\nproperty uchar r\nproperty list uchar float coeffs\n"
               "property double shininess\nelement face 1\nproperty list uchar int vertex_indices\n"
               "element camera 1\nproperty float a\nproperty float b\nend_header\n" +
               b.data);
    const CollectingSink s = read_file(file.path());
    EXPECT_EQ(s.positions, (std::vector<double>{0, 0, -1, 1, 2, -1, 2, 4, -1}));
    EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{{2, 1, 0}}));
    EXPECT_EQ(s.stats.skipped_elements, 3u);
    ASSERT_EQ(s.stats.warnings.size(), 2u);
    EXPECT_NE(s.stats.warnings[0].find("material"), std::string::npos);
    EXPECT_NE(s.stats.warnings[1].find("camera"), std::string::npos);
  }
}

TEST(PlyRead, UnknownElementsAreSkippedAscii) {
  TempFile file("unknown_ascii.ply");
  file.write(
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement material 2\nproperty uchar r\nproperty list uchar float coeffs\n"
      "element face 1\nproperty list uchar int vertex_indices\nelement camera 1\n"
      "property float a\nend_header\n0 0 0\n1 0 0\n0 1 0\n7 2 1 2\n8 0\n3 0 1 2\n0.5\n");
  const CollectingSink s = read_file(file.path());
  EXPECT_EQ(s.n_vertices(), 3u);
  EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{{0, 1, 2}}));
  EXPECT_EQ(s.stats.skipped_elements, 3u);
}

TEST(PlyRead, BatchesProgressAndCancel) {
  const CollectingSink src = synthetic(Precision::Float32, 10, 7);
  TempFile file("batches.ply");
  write_file(src, file.path());
  ReadOptions o;
  o.batch_size = 3;
  std::vector<double> fractions;
  o.progress = [&](double f) {
    fractions.push_back(f);
    return true;
  };
  const CollectingSink s = read_file(file.path(), o);
  EXPECT_EQ(s.events, (std::vector<std::string>{"v 0 3", "v 3 3", "v 6 3", "v 9 1", "f 0 3",
                                                "f 3 3", "f 6 1"}));
  ASSERT_GE(fractions.size(), 7u);
  EXPECT_TRUE(std::is_sorted(fractions.begin(), fractions.end()));
  EXPECT_GE(fractions.front(), 0.0);
  EXPECT_EQ(fractions.back(), 1.0);

  o.progress = [](double) { return false; };
  CollectingSink cancelled;
  EXPECT_THROW(read_ply(file.path(), cancelled, o), Cancelled);
  EXPECT_EQ(cancelled.ends, 0);
}

// ---------------------------------------------------------------------------- round trips

void expect_byte_identical_round_trip(Precision precision, PlyFormat format) {
  const CollectingSink src = synthetic(precision);
  TempFile first("rt_first.ply"), second("rt_second.ply");
  write_file(src, first.path(), {format}, 13);
  ReadOptions o;
  o.batch_size = 7;
  const CollectingSink read1 = read_file(first.path(), o);
  EXPECT_EQ(read1.header.metadata.source_format, ply_source_format(format));
  EXPECT_EQ(read1.header.precision, precision);
  EXPECT_EQ(stream_difference(with_source_format(src, read1), read1), "");
  write_file(read1, second.path(), {}, 5);  // the format comes from source_format
  const std::string a = first.read(), b = second.read();
  EXPECT_GT(a.size(), 1000u);
  EXPECT_TRUE(a == b) << "files differ";
  EXPECT_EQ(stream_difference(read1, read_file(second.path())), "");
}

TEST(PlyRoundTrip, ByteIdenticalAscii) {
  expect_byte_identical_round_trip(Precision::Float32, PlyFormat::Ascii);
  expect_byte_identical_round_trip(Precision::Float64, PlyFormat::Ascii);
}
TEST(PlyRoundTrip, ByteIdenticalBinaryLittleEndian) {
  expect_byte_identical_round_trip(Precision::Float32, PlyFormat::BinaryLittleEndian);
  expect_byte_identical_round_trip(Precision::Float64, PlyFormat::BinaryLittleEndian);
}
TEST(PlyRoundTrip, ByteIdenticalBinaryBigEndian) {
  expect_byte_identical_round_trip(Precision::Float32, PlyFormat::BinaryBigEndian);
  expect_byte_identical_round_trip(Precision::Float64, PlyFormat::BinaryBigEndian);
}

TEST(PlyRoundTrip, HandWrittenAsciiFileInShortestFormIsReproduced) {
  TempFile in("hand.ply"), out("hand_out.ply");
  const std::string text = std::string(kTinyHeader) +
                           "0 0 0 0 0 1 255 0 0 0.5\n"
                           "1.5 0 0 0 0 1 0 255 0 0.25\n"
                           "1 -2.25 1000 0 0.6 0.8 0 0 255 0.001\n"
                           "0 1 0.1 0 0 -1 10 20 30 -7\n"
                           "3 0 1 2 200 100 50 3\n"
                           "4 0 1 2 3 0 0 0 -1\n";
  in.write(text);
  write_file(read_file(in.path()), out.path());
  EXPECT_EQ(out.read(), text);
}

TEST(PlyRoundTrip, WriterHeaderLayout) {
  CollectingSink src = synthetic(Precision::Float64, 3, 1);
  src.header.metadata.face_count_type = ScalarType::UInt16;
  src.header.metadata.face_index_type = ScalarType::UInt32;
  TempFile file("layout.ply");
  write_file(src, file.path(), {PlyFormat::Ascii});
  const std::string text = file.read();
  const std::string header = text.substr(0, text.find("end_header\n") + 11);
  EXPECT_EQ(header,
            "ply\nformat ascii 1.0\ncomment synthetic scan\ncomment   indented comment\ncomment \n"
            "obj_info generator test_ply\nelement vertex 3\nproperty double x\n"
            "property double y\nproperty double z\nproperty float nx\nproperty float ny\n"
            "property float nz\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
            "property uchar alpha\nproperty float quality\nproperty double confidence\n"
            "property ushort intensity\nproperty char flags\nproperty short segment\n"
            "property int label\nproperty uint id\nproperty float s\nproperty float t\n"
            "element face 1\nproperty list ushort uint vertex_indices\nproperty uchar red\n"
            "property uchar green\nproperty uchar blue\nproperty int material\nend_header\n");
}

TEST(PlyRoundTrip, WriterBinaryBytesAreExact) {
  for (bool big : {false, true}) {
    for (bool with_face_attr : {false, true}) {
      SCOPED_TRACE(std::string(big ? "big" : "little") + (with_face_attr ? " with" : " without") +
                   " face attribute");
      CollectingSink src;
      src.header.precision = Precision::Float32;
      src.header.metadata.vertex_attributes = {
          spec("color", 3, ScalarType::UInt8, {"red", "green", "blue"}, 255)};
      src.positions = {0.5, -1, 2, 3, 4, 5, 6, 7, 8.25};
      src.vertex_attrs = {{1, 0, 128 / 255.0, 0, 1, 0, 0, 0, 1}};
      src.faces = {{0, 1, 2}, {2, 1, 0, 1}};
      if (with_face_attr) {
        src.header.metadata.face_attributes = {
            spec("quality", 1, ScalarType::Float64, {"quality"})};
        src.face_attrs = {{0.125, -3}};
      }
      TempFile file("bytes.ply");
      write_file(src, file.path(),
                 {big ? PlyFormat::BinaryBigEndian : PlyFormat::BinaryLittleEndian});
      Bytes b(big);
      const uint8_t colors[3][3] = {{255, 0, 128}, {0, 255, 0}, {0, 0, 255}};
      for (int v = 0; v < 3; ++v) {
        for (int c = 0; c < 3; ++c) b.put(float(src.positions[3 * v + c]));
        for (int c = 0; c < 3; ++c) b.put(colors[v][c]);
      }
      b.put(uint8_t(3)).put(int32_t(0)).put(int32_t(1)).put(int32_t(2));
      if (with_face_attr) b.put(0.125);
      b.put(uint8_t(4)).put(int32_t(2)).put(int32_t(1)).put(int32_t(0)).put(int32_t(1));
      if (with_face_attr) b.put(-3.0);
      const std::string expected =
          std::string("ply\nformat ") + (big ? "binary_big_endian" : "binary_little_endian") +
          " 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
          "property uchar red\nproperty uchar green\nproperty uchar blue\nelement face 2\n"
          "property list uchar int vertex_indices\n" +
          (with_face_attr ? "property double quality\n" : "") + "end_header\n" + b.data;
      EXPECT_TRUE(file.read() == expected);
      const CollectingSink back = read_file(file.path());
      EXPECT_EQ(back.faces, src.faces);
      EXPECT_EQ(back.positions, src.positions);
    }
  }
}

// ---------------------------------------------------------------------------- malformed input

TEST(PlyErrors, BadMagic) {
  TempFile file("magic.ply");
  file.write("plx\nformat ascii 1.0\nend_header\n");
  const std::string msg = format_error(file.path());
  EXPECT_TRUE(contains(msg, file.path() + ":line 1:")) << msg;
  file.write("");
  EXPECT_TRUE(contains(format_error(file.path()), "line 1"));
  file.write("ply extra\nformat ascii 1.0\nend_header\n");
  EXPECT_TRUE(contains(format_error(file.path()), "line 1"));
}

TEST(PlyErrors, UnknownFormatAndVersion) {
  TempFile file("format.ply");
  file.write("ply\nformat binary_middle_endian 1.0\nelement vertex 0\nend_header\n");
  std::string msg = format_error(file.path());
  EXPECT_TRUE(contains(msg, file.path() + ":line 2:")) << msg;
  EXPECT_TRUE(contains(msg, "binary_middle_endian")) << msg;
  file.write("ply\nformat ascii 2.0\nend_header\n");
  EXPECT_TRUE(contains(format_error(file.path()), ":line 2:"));
  file.write("ply\ncomment no format\nend_header\n");
  EXPECT_TRUE(contains(format_error(file.path()), "format"));
}

TEST(PlyErrors, UnknownPropertyTypeAndKeyword) {
  TempFile file("type.ply");
  file.write(
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty flot y\nend_header\n");
  std::string msg = format_error(file.path());
  EXPECT_TRUE(contains(msg, file.path() + ":line 5:")) << msg;
  EXPECT_TRUE(contains(msg, "flot")) << msg;
  file.write(
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty list uchar intt vertex_indices\n"
      "end_header\n");
  EXPECT_TRUE(contains(format_error(file.path()), ":line 4:"));
  file.write("ply\nformat ascii 1.0\nelemnt vertex 1\nend_header\n");
  EXPECT_TRUE(contains(format_error(file.path()), ":line 3:"));
  file.write("ply\nformat ascii 1.0\nelement vertex -3\nend_header\n");
  EXPECT_TRUE(contains(format_error(file.path()), ":line 3:"));
  file.write("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n");
  EXPECT_TRUE(contains(format_error(file.path()), "end_header"));
}

TEST(PlyErrors, MissingXProperty) {
  TempFile file("nox.ply");
  file.write(
      "ply\nformat ascii 1.0\ncomment c\nelement vertex 1\nproperty float y\n"
      "property float z\nend_header\n1 2\n");
  const std::string msg = format_error(file.path());
  EXPECT_TRUE(contains(msg, file.path() + ":line 4:")) << msg;
  EXPECT_TRUE(contains(msg, "property x")) << msg;
}

TEST(PlyErrors, FaceElementWithoutIndexList) {
  TempFile file("nolist.ply");
  file.write(
      "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
      "property float z\nelement face 0\nproperty int vertex_indices\nend_header\n");
  EXPECT_TRUE(contains(format_error(file.path()), ":line 8:"));
}

TEST(PlyErrors, FacesBeforeVerticesAreRejected) {
  TempFile file("order.ply");
  file.write(
      "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\n"
      "element vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
      "3 0 1 2\n0 0 0\n1 0 0\n0 1 0\n");
  const std::string msg = format_error(file.path());
  EXPECT_TRUE(contains(msg, ":line 3:")) << msg;
  EXPECT_TRUE(contains(msg, "not supported")) << msg;
}

std::string binary_triangle_file(bool big, int nv, const std::vector<std::vector<int32_t>>& faces,
                                 size_t* header_size = nullptr, const std::vector<float>& xs = {}) {
  const std::string header =
      std::string("ply\nformat ") + (big ? "binary_big_endian" : "binary_little_endian") +
      " 1.0\nelement vertex " + std::to_string(nv) +
      "\nproperty float x\nproperty float y\nproperty float z\nelement face " +
      std::to_string(faces.size()) + "\nproperty list uchar int vertex_indices\nend_header\n";
  if (header_size) *header_size = header.size();
  Bytes b(big);
  for (int i = 0; i < nv; ++i) {
    b.put(i < int(xs.size()) ? xs[i] : float(i)).put(float(i % 2)).put(0.5f);
  }
  for (const auto& f : faces) {
    b.put(uint8_t(f.size()));
    for (int32_t v : f) b.put(v);
  }
  return header + b.data;
}

TEST(PlyErrors, TruncatedBinaryDataNamesTheByte) {
  size_t h = 0;
  std::string data = binary_triangle_file(false, 3, {{0, 1, 2}, {2, 1, 0}}, &h);
  TempFile file("trunc.ply");
  file.write(data.substr(0, data.size() - 6));  // face 1 cut
  std::string msg = format_error(file.path());
  EXPECT_TRUE(contains(msg, file.path() + ":byte " + std::to_string(h + 36 + 13) + ":")) << msg;
  EXPECT_TRUE(contains(msg, "face 1 of 2")) << msg;
  file.write(data.substr(0, h + 12 + 5));  // vertex 1 cut
  msg = format_error(file.path());
  EXPECT_TRUE(contains(msg, ":byte " + std::to_string(h + 12) + ":")) << msg;
  EXPECT_TRUE(contains(msg, "vertex 1 of 3")) << msg;
}

TEST(PlyErrors, TruncatedAsciiDataNamesTheLine) {
  TempFile file("trunc_ascii.ply");
  file.write(std::string(kTinyHeader) +
             "0 0 0 0 0 1 255 0 0 0.5\n1 0 0 0 0 1 0 255 0 0.25\n1 1 0 0 0 1 0 0 255 1\n");
  std::string msg = format_error(file.path());
  EXPECT_TRUE(contains(msg, file.path() + ":line 27:")) << msg;
  EXPECT_TRUE(contains(msg, "vertex 3 of 4")) << msg;
  file.write(std::string(kTinyHeader) +
             "0 0 0 0 0 1 255 0 0 0.5\n1 0 0 0 0 1 0 255\n");  // short line
  msg = format_error(file.path());
  EXPECT_TRUE(contains(msg, file.path() + ":line 25:")) << msg;
  EXPECT_TRUE(contains(msg, "blue")) << msg;
  file.write(std::string(kTinyHeader) + "0 0 0 0 0 1 255 0 0 0.5 99\n");
  EXPECT_TRUE(contains(format_error(file.path()), ":line 24:"));
  file.write(std::string(kTinyHeader) + "0 0 zero 0 0 1 255 0 0 0.5\n");
  EXPECT_TRUE(contains(format_error(file.path()), ":line 24:"));
  file.write(std::string(kTinyHeader) + "0 0 0 0 0 1 256 0 0 0.5\n");  // does not fit uchar
  EXPECT_TRUE(contains(format_error(file.path()), ":line 24:"));
}

TEST(PlyErrors, CountsBeyondTheFileSizeFailBeforeTheSinkSeesThem) {
  // A small file may declare 10^11 vertices or 10^12 faces. The read fails where the data end,
  // as for any truncated file, and the sink (MeshBuilder reserves the declared counts) never
  // gets a header.
  TempFile ascii("huge_ascii.ply"), bin("huge_bin.ply");
  ascii.write(
      "ply\nformat ascii 1.0\nelement vertex 100000000000\nproperty float x\n"
      "property float y\nproperty float z\nend_header\n0 0 0\n");
  size_t h = 0;
  std::string data = binary_triangle_file(false, 3, {{0, 1, 2}}, &h);
  const std::string declared = "element face 1\n";
  data.replace(data.find(declared), declared.size(), "element face 1000000000000\n");
  h += 12;  // the longer count
  bin.write(data);
  for (const TempFile* f : {&ascii, &bin}) {
    HalfedgeMesh mesh;
    MeshBuilder builder(mesh);
    try {
      read_ply(f->path(), builder);
      ADD_FAILURE() << "no FormatError reading " << f->path();
    } catch (const FormatError& e) {
      const std::string msg = e.what();
      if (f == &ascii) {
        EXPECT_TRUE(contains(msg, f->path() + ":line 9:")) << msg;
        EXPECT_TRUE(contains(msg, "vertex 1 of 100000000000 is missing")) << msg;
      } else {
        EXPECT_TRUE(contains(msg, f->path() + ":byte " + std::to_string(h + 36 + 13) + ":")) << msg;
        EXPECT_TRUE(contains(msg, "face 1 of 1000000000000")) << msg;
      }
    }
    EXPECT_EQ(mesh.n_vertices(), 0u);
  }
}

TEST(PlyErrors, NegativeListCount) {
  TempFile file("negative.ply");
  file.write(
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list char int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n0 1 0\n-3 0 1 2\n");
  std::string msg = format_error(file.path());
  EXPECT_TRUE(contains(msg, ":line 13:")) << msg;
  EXPECT_TRUE(contains(msg, "negative")) << msg;
  ReadOptions lenient;
  lenient.lenient = true;
  EXPECT_TRUE(contains(format_error(file.path(), lenient), "negative"));

  Bytes b(false);
  for (int i = 0; i < 9; ++i) b.put(0.0f);
  b.put(int8_t(-1));
  const std::string header =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
      "property float y\nproperty float z\nelement face 1\n"
      "property list char int vertex_indices\nend_header\n";
  file.write(header + b.data);
  msg = format_error(file.path());
  EXPECT_TRUE(contains(msg, ":byte " + std::to_string(header.size() + 36) + ":")) << msg;
  EXPECT_TRUE(contains(msg, "negative")) << msg;
}

TEST(PlyErrors, OutOfRangeIndexStrictAndLenient) {
  size_t h = 0;
  TempFile bin("range.ply"), ascii("range_ascii.ply");
  bin.write(binary_triangle_file(false, 4, {{0, 1, 2}, {0, 4, 2}, {-1, 1, 2}, {1, 2, 3}}, &h));
  std::string msg = format_error(bin.path());
  EXPECT_TRUE(contains(msg, bin.path() + ":byte " + std::to_string(h + 48 + 13) + ":")) << msg;
  EXPECT_TRUE(contains(msg, "index 4 out of range")) << msg;

  ascii.write(std::string(kTinyHeader) +
              "0 0 0 0 0 1 255 0 0 0.5\n1 0 0 0 0 1 0 255 0 0.25\n1 1 0 0 0 1 0 0 255 1\n"
              "0 1 0 0 0 1 0 0 255 1\n3 0 1 2 1 2 3 4\n4 0 1 2 9 1 2 3 4\n");
  msg = format_error(ascii.path());
  EXPECT_TRUE(contains(msg, ascii.path() + ":line 29:")) << msg;
  EXPECT_TRUE(contains(msg, "face 1")) << msg;

  ReadOptions lenient;
  lenient.lenient = true;
  const CollectingSink s = read_file(bin.path(), lenient);
  EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{{0, 1, 2}, {1, 2, 3}}));
  EXPECT_EQ(s.stats.skipped_faces, 2u);
  const CollectingSink t = read_file(ascii.path(), lenient);
  EXPECT_EQ(t.faces, (std::vector<std::vector<uint64_t>>{{0, 1, 2}}));
  EXPECT_EQ(t.face_attrs[1], (std::vector<double>{4}));
  EXPECT_EQ(t.stats.skipped_faces, 1u);
}

TEST(PlyErrors, NonFiniteCoordinateStrictAndLenient) {
  size_t h = 0;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  TempFile bin("nan.ply"), ascii("nan_ascii.ply");
  bin.write(binary_triangle_file(true, 5, {{0, 2, 3}, {0, 1, 2}, {3, 2, 4}, {4, 0, 2}}, &h,
                                 {0, nan, 2, 3, inf}));
  std::string msg = format_error(bin.path());
  EXPECT_TRUE(contains(msg, bin.path() + ":byte " + std::to_string(h + 12) + ":")) << msg;
  EXPECT_TRUE(contains(msg, "vertex 1")) << msg;

  ascii.write(
      "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
      "property float z\nelement face 4\nproperty list uchar int vertex_indices\n"
      "end_header\n0 0 0.5\nnan 1 0.5\n2 0 0.5\n3 1 0.5\n-inf 0 0.5\n"
      "3 0 2 3\n3 0 1 2\n3 3 2 4\n3 4 0 2\n");
  msg = format_error(ascii.path());
  EXPECT_TRUE(contains(msg, ascii.path() + ":line 11:")) << msg;

  ReadOptions lenient;
  lenient.lenient = true;
  lenient.batch_size = 2;
  for (const TempFile* f : {&bin, &ascii}) {
    const CollectingSink s = read_file(f->path(), lenient);
    // Vertices 1 and 4 are dropped, 2 and 3 become 1 and 2; faces using 1 or 4 are skipped.
    EXPECT_EQ(s.n_vertices(), 3u);
    EXPECT_EQ(s.positions[3], 2.0);
    EXPECT_EQ(s.positions[6], 3.0);
    EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{{0, 1, 2}}));
    EXPECT_EQ(s.stats.skipped_vertices, 2u);
    EXPECT_EQ(s.stats.skipped_faces, 3u);
    EXPECT_EQ(s.header.vertex_count, 5u);  // as declared
  }
}

TEST(PlyErrors, MissingFileIsAnIoError) {
  CollectingSink sink;
  EXPECT_THROW(read_ply("/nonexistent/dir/none.ply", sink), IoError);
}

// ---------------------------------------------------------------------------- writer errors

TEST(PlyWrite, NeedsCountsInTheHeader) {
  TempFile file("nocount.ply");
  PlyWriter writer(file.path());
  StreamHeader h;
  h.vertex_count = 3;
  EXPECT_THROW(writer.begin(h), InvalidArgument);
}

TEST(PlyWrite, IndexOrFaceSizeNotFittingTheTypeIsRejected) {
  CollectingSink src = synthetic(Precision::Float32, 300, 2);
  src.header.metadata.face_index_type = ScalarType::UInt8;
  src.faces[1] = {3, 299, 7};
  TempFile file("fit.ply");
  for (PlyFormat f : {PlyFormat::Ascii, PlyFormat::BinaryLittleEndian}) {
    EXPECT_THROW(write_file(src, file.path(), {f}), InvalidArgument);
  }
  src.header.metadata.face_index_type = ScalarType::Int32;
  src.faces[1].clear();
  for (uint64_t i = 0; i < 256; ++i) src.faces[1].push_back(i);
  EXPECT_THROW(write_file(src, file.path()), InvalidArgument);
}

TEST(PlyWrite, IntegerColumnsRoundClampOrReject) {
  CollectingSink src;
  src.header.metadata.vertex_attributes = {
      spec("color", 3, ScalarType::UInt8, {"red", "green", "blue"}, 255),
      spec("id", 1, ScalarType::UInt32, {"id"}), spec("label", 1, ScalarType::Int16, {"label"})};
  src.positions = {0, 0, 0};
  src.vertex_attrs = {{1.5, -0.2, 0.5}, {-1}, {41.6}};
  TempFile file("ints.ply");
  write_file(src, file.path(), {PlyFormat::Ascii});
  const std::string text = file.read();
  // Colors are clamped to [0,255] after scaling; a negative uint is an int32 bit pattern.
  EXPECT_TRUE(contains(text, "end_header\n0 0 0 255 0 128 4294967295 42\n")) << text;
  src.vertex_attrs[2] = {40000};  // does not fit short
  EXPECT_THROW(write_file(src, file.path(), {PlyFormat::BinaryLittleEndian}), InvalidArgument);
  src.vertex_attrs[2] = {std::nan("")};
  EXPECT_THROW(write_file(src, file.path(), {PlyFormat::Ascii}), InvalidArgument);
}

TEST(PlyWrite, WriteFailuresAreIoErrors) {
  EXPECT_THROW(PlyWriter("/nonexistent/dir/out.ply"), IoError);
  if (std::filesystem::exists("/dev/full")) {
    const CollectingSink src = synthetic(Precision::Float64, 20000, 10);
    EXPECT_THROW(write_file(src, "/dev/full"), IoError);
  }
}

TEST(PlyWrite, CornerAttributesAreIgnoredAndDefaultColumnNamesUsed) {
  CollectingSink src = synthetic(Precision::Float32, 5, 2);
  src.header.metadata.vertex_attributes[0].file_names.clear();  // normal -> nx ny nz
  src.header.metadata.vertex_attributes[3].file_names.clear();  // confidence
  src.header.metadata.corner_attributes = {spec("texcoord", 2, ScalarType::Float32, {})};
  size_t corners = 0;
  for (const auto& f : src.faces) corners += f.size();
  src.corner_attrs.assign(1, std::vector<double>(2 * corners, 0.5));
  TempFile file("corner.ply");
  write_file(src, file.path());
  const CollectingSink s = read_file(file.path());
  EXPECT_TRUE(s.header.metadata.corner_attributes.empty());
  EXPECT_EQ(s.header.metadata.vertex_attributes[0].name, "normal");
  EXPECT_EQ(s.header.metadata.vertex_attributes[3].name, "confidence");
  EXPECT_EQ(s.faces, src.faces);
}

TEST(PlyWrite, LenientReadIntoWriterPatchesTheCounts) {
  size_t h = 0;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  TempFile in("lenient_in.ply"), out("lenient_out.ply");
  in.write(binary_triangle_file(false, 12, {{0, 1, 2}, {0, 1, 11}, {2, 3, 4}, {7, 8, 40}}, &h,
                                {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, nan}));
  ReadOptions lenient;
  lenient.lenient = true;
  {
    PlyWriter writer(out.path());
    read_ply(in.path(), writer, lenient);
  }
  const std::string text = out.read();
  EXPECT_TRUE(contains(text, "element vertex 11\n")) << text.substr(0, 200);
  EXPECT_TRUE(contains(text, "element face 2\n")) << text.substr(0, 200);
  const CollectingSink s = read_file(out.path());  // strict: a valid file
  EXPECT_EQ(s.n_vertices(), 11u);
  EXPECT_EQ(s.faces, (std::vector<std::vector<uint64_t>>{{0, 1, 2}, {2, 3, 4}}));

  // A drop to fewer digits keeps the width with leading zeros.
  CollectingSink src = synthetic(Precision::Float32, 10, 12);
  src.positions[3 * 9] = std::numeric_limits<double>::quiet_NaN();
  TempFile src_file("lenient_src.ply"), patched("lenient_patched.ply");
  write_file(src, src_file.path(), {PlyFormat::Ascii});
  {
    PlyWriter writer(patched.path(), {PlyFormat::Ascii});
    read_ply(src_file.path(), writer, lenient);
  }
  const std::string p = patched.read();
  EXPECT_TRUE(contains(p, "element vertex 09\n")) << p.substr(0, 300);
  const CollectingSink r = read_file(patched.path());
  EXPECT_EQ(r.n_vertices(), 9u);
}

}  // namespace
}  // namespace meshpipe
