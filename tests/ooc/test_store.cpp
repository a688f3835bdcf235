// Tests of the out-of-core store: chunk file container, chunk codec (exact round trips),
// manifest JSON, Store generations and garbage collection, corruption detection by section,
// verify_store (clean stores, corrupt files, inconsistent seams) and crash safety under
// SIGKILL.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <random>
#include <thread>

#include "ooc/store/chunk_codec.h"
#include "ooc/store/chunk_file.h"
#include "ooc/store/manifest.h"
#include "ooc/store/store.h"

using namespace meshpipe;
namespace fs = std::filesystem;

namespace {

// ------------------------------------------------------------------ helpers

/// A fresh empty directory path (not created) under `base`, removed on destruction.
struct TempDir {
  std::string path;
  explicit TempDir(const std::string& tag, const std::string& base = "") {
    static int counter = 0;
    fs::path root = base.empty() ? fs::temp_directory_path() : fs::path(base);
    path = (root / ("meshpipe_store_" + tag + "_" + std::to_string(::getpid()) + "_" +
                    std::to_string(counter++)))
               .string();
    fs::remove_all(path);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

std::vector<uint8_t> read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), {});
}
void write_bytes(const std::string& path, const std::vector<uint8_t>& b) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}
std::string read_text(const std::string& path) {
  auto b = read_bytes(path);
  return std::string(b.begin(), b.end());
}
void write_text(const std::string& path, const std::string& s) {
  write_bytes(path, std::vector<uint8_t>(s.begin(), s.end()));
}

/// Properties of every type on every element kind, with values that depend on the index.
void add_all_properties(HalfedgeMesh& m, double salt = 0) {
  auto vi = m.add_vertex_property<int32_t>("label", 7);
  auto vf = m.add_vertex_property<float>("quality", 0.5f);
  auto vd = m.add_vertex_property<double>("height", -1.25);
  auto v2 = m.add_vertex_property<Vec2>("uv", Vec2(0.25, 0.75));
  auto v3 = m.add_vertex_property<Vec3>("normal", Vec3(0, 0, 1));
  auto v4 = m.add_vertex_property<Vec4>("color", Vec4(1, 1, 1, 1));
  for (size_t i = 0; i < m.vertices_size(); ++i) {
    vi[i] = static_cast<int32_t>(i * 37) - 100;
    vf[i] = 0.1f * static_cast<float>(i) + static_cast<float>(salt);
    vd[i] = 1.0 / 3.0 + static_cast<double>(i) + salt;
    v2[i] = Vec2(i * 0.5, -static_cast<double>(i));
    v3[i] = Vec3(std::sqrt(2.0) * i, 1e-300, -0.0);
    v4[i] = Vec4(i / 255.0, 0.1, 0.2, 1.0);
  }
  auto hp = m.add_halfedge_property<Vec2>("texcoord", Vec2(-1, -1));
  for (size_t i = 0; i < m.halfedges_size(); ++i) hp[i] = Vec2(i * 0.125, i * 0.0625 + salt);
  auto ep = m.add_edge_property<float>("crease", 0.0f);
  auto ei = m.add_edge_property<int32_t>("feature", -1);
  for (size_t i = 0; i < m.edges_size(); ++i) {
    ep[i] = static_cast<float>(i) * 0.3f;
    ei[i] = static_cast<int32_t>(i % 3);
  }
  auto fi = m.add_face_property<int32_t>("material", 0);
  auto fn = m.add_face_property<Vec3>("fnormal", Vec3(0, 0, 0));
  auto fd = m.add_face_property<double>("area", 0.0);
  for (size_t i = 0; i < m.faces_size(); ++i) {
    fi[i] = static_cast<int32_t>(i) + 1;
    fn[i] = Vec3(0.5, -0.5, i + salt);
    fd[i] = std::nextafter(1.0, 2.0) * (i + 1);
  }
}

/// A unit square split along its diagonal a-c into two triangles in two chunks: chunk 0 holds
/// (a, b, c), chunk 1 holds (a, c, d); a and c are seam vertices owned by chunk 0, the
/// diagonal is a border edge of both chunks.
struct TwoChunks {
  Chunk c0{0}, c1{1};
  TwoChunks(double z = 0, bool properties = true) {
    HalfedgeMesh& m0 = c0.mesh;
    Vertex a0 = m0.add_vertex(Vec3(0, 0, z)), b0 = m0.add_vertex(Vec3(1, 0, z)),
           k0 = m0.add_vertex(Vec3(1, 1, z));
    m0.add_triangle(a0, b0, k0);
    c0.global_ids = {10, 11, 12};
    HalfedgeMesh& m1 = c1.mesh;
    Vertex a1 = m1.add_vertex(Vec3(0, 0, z)), k1 = m1.add_vertex(Vec3(1, 1, z)),
           d1 = m1.add_vertex(Vec3(0, 1, z));
    m1.add_triangle(a1, k1, d1);
    c1.global_ids = {10, 12, 13};

    SeamTable& s0 = c0.seams;
    s0.vertex_local = {a0.idx(), k0.idx()};
    s0.vertex_global = {10, 12};
    s0.vertex_owner = {0, 0};
    s0.copy_offsets = {0, 1, 2};
    s0.copy_chunks = {1, 1};
    Halfedge b = m0.find_halfedge(a0, k0);  // boundary in chunk 0
    Halfedge t = m1.find_halfedge(a1, k1);  // face halfedge in chunk 1, same direction
    s0.border_halfedge = {b.idx()};
    s0.twin_chunk = {1};
    s0.twin_halfedge = {t.idx()};

    SeamTable& s1 = c1.seams;
    s1.vertex_local = {a1.idx(), k1.idx()};
    s1.vertex_global = {10, 12};
    s1.vertex_owner = {0, 0};
    s1.copy_offsets = {0, 1, 2};
    s1.copy_chunks = {0, 0};
    s1.border_halfedge = {t.idx() ^ 1u};
    s1.twin_chunk = {0};
    s1.twin_halfedge = {b.idx() ^ 1u};
    if (properties) {
      add_all_properties(m0, z);
      add_all_properties(m1, z + 100);
    }
  }
};

/// Round each coordinate to float32. (Through a volatile: GCC 12.2 at -O2 was seen to fold
/// (double)(float)x into x in vectorized code, and Vec3::cast<float>().cast<double>() too.)
Vec3 to_float(const Vec3& v) {
  Vec3 r;
  for (int k = 0; k < 3; ++k) {
    volatile float f = static_cast<float>(v[k]);
    r[k] = f;
  }
  return r;
}

/// An n x n grid of quads split into triangles (2 n^2 faces), positions jittered like a scan.
Chunk grid_chunk(uint32_t id, int n, Precision precision, uint64_t seed = 1) {
  Chunk c(id);
  HalfedgeMesh& m = c.mesh;
  m.set_precision(precision);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jitter(-0.2, 0.2);
  std::vector<Vertex> v;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) {
      Vec3 p(i + jitter(rng), j + jitter(rng), 0.05 * std::sin(i * 0.1) * std::cos(j * 0.07));
      if (precision == Precision::Float32)
        p = to_float(p);
      else
        p += Vec3(4.5e6, 5.3e6, 312.0);  // georeferenced
      v.push_back(m.add_vertex(p));
    }
  auto at = [&](int i, int j) { return v[j * (n + 1) + i]; };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      m.add_triangle(at(i, j), at(i + 1, j), at(i + 1, j + 1));
      m.add_triangle(at(i, j), at(i + 1, j + 1), at(i, j + 1));
    }
  c.global_ids.resize(m.vertices_size());
  for (size_t i = 0; i < c.global_ids.size(); ++i) c.global_ids[i] = 1000000 + i + (i / 4096) * 7;
  return c;
}

template <class T>
void expect_same_array(const BasePropertyArray& a, const BasePropertyArray& b) {
  auto& x = static_cast<const PropertyArray<T>&>(a);
  auto& y = static_cast<const PropertyArray<T>&>(b);
  ASSERT_EQ(x.vector().size(), y.vector().size()) << a.name();
  if (!x.vector().empty()) {
    EXPECT_EQ(0, std::memcmp(x.vector().data(), y.vector().data(), x.vector().size() * sizeof(T)))
        << a.name();
  }
  EXPECT_EQ(0, std::memcmp(&x.default_value(), &y.default_value(), sizeof(T))) << a.name();
}

void expect_same_properties(const PropertyContainer& a, const PropertyContainer& b) {
  std::vector<std::shared_ptr<BasePropertyArray>> ua, ub;
  for (auto& p : a.arrays())
    if (p->name().compare(0, 3, "mp:") != 0) ua.push_back(p);
  for (auto& p : b.arrays())
    if (p->name().compare(0, 3, "mp:") != 0) ub.push_back(p);
  ASSERT_EQ(ua.size(), ub.size());
  for (size_t i = 0; i < ua.size(); ++i) {
    ASSERT_EQ(ua[i]->name(), ub[i]->name());  // same order
    ASSERT_EQ(ua[i]->type(), ub[i]->type()) << ua[i]->name();
    switch (ua[i]->type()) {
      case PropertyType::Int:
        expect_same_array<int32_t>(*ua[i], *ub[i]);
        break;
      case PropertyType::Float:
        expect_same_array<float>(*ua[i], *ub[i]);
        break;
      case PropertyType::Double:
        expect_same_array<double>(*ua[i], *ub[i]);
        break;
      case PropertyType::Vec2:
        expect_same_array<Vec2>(*ua[i], *ub[i]);
        break;
      case PropertyType::Vec3:
        expect_same_array<Vec3>(*ua[i], *ub[i]);
        break;
      case PropertyType::Vec4:
        expect_same_array<Vec4>(*ua[i], *ub[i]);
        break;
      default:
        ADD_FAILURE() << "unexpected type";
    }
  }
}

/// Exact equality of two chunks: positions bit for bit, connectivity, properties, seams.
void expect_same_chunk(const Chunk& a, const Chunk& b) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.mesh.chunk_id(), b.mesh.chunk_id());
  EXPECT_EQ(a.mesh.precision(), b.mesh.precision());
  ASSERT_EQ(a.mesh.vertices_size(), b.mesh.vertices_size());
  ASSERT_EQ(a.mesh.halfedges_size(), b.mesh.halfedges_size());
  ASSERT_EQ(a.mesh.faces_size(), b.mesh.faces_size());
  if (!a.mesh.positions().empty()) {
    EXPECT_EQ(0, std::memcmp(a.mesh.positions().data(), b.mesh.positions().data(),
                             a.mesh.positions().size() * sizeof(Vec3)));
  }
  MeshConnectivity x = a.mesh.export_connectivity(), y = b.mesh.export_connectivity();
  EXPECT_EQ(x.vertex_halfedge, y.vertex_halfedge);
  EXPECT_EQ(x.halfedge_vertex, y.halfedge_vertex);
  EXPECT_EQ(x.halfedge_next, y.halfedge_next);
  EXPECT_EQ(x.halfedge_prev, y.halfedge_prev);
  EXPECT_EQ(x.halfedge_face, y.halfedge_face);
  EXPECT_EQ(x.face_halfedge, y.face_halfedge);
  EXPECT_EQ(a.global_ids, b.global_ids);
  EXPECT_TRUE(a.seams == b.seams);
  expect_same_properties(a.mesh.vertex_property_container(), b.mesh.vertex_property_container());
  expect_same_properties(a.mesh.halfedge_property_container(),
                         b.mesh.halfedge_property_container());
  expect_same_properties(a.mesh.edge_property_container(), b.mesh.edge_property_container());
  expect_same_properties(a.mesh.face_property_container(), b.mesh.face_property_container());
  EXPECT_EQ(file_metadata_to_json(a.mesh.metadata()), file_metadata_to_json(b.mesh.metadata()));
  auto topo = b.mesh.check_topology();
  EXPECT_TRUE(topo.ok()) << (topo.errors.empty() ? "" : topo.errors.front());
}

Chunk round_trip(const Chunk& c) {
  return decode_chunk(encode_chunk(c), "mem.bin", c.id);
}

/// Decoding `bytes` must throw a CorruptError for chunk `id` naming `section`.
void expect_corrupt(const std::vector<uint8_t>& bytes, uint32_t id, const std::string& section,
                    const std::string& context) {
  try {
    decode_chunk(bytes, "test.bin", id);
    ADD_FAILURE() << context << ": no error";
  } catch (const CorruptError& e) {
    EXPECT_EQ(e.chunk(), id) << context;
    EXPECT_EQ(e.section(), section) << context << ": " << e.what();
    std::string what = e.what();
    EXPECT_NE(what.find("chunk " + std::to_string(id)), std::string::npos) << what;
    EXPECT_NE(what.find("'" + section + "'"), std::string::npos) << what;
    EXPECT_NE(what.find("test.bin"), std::string::npos) << what;
  }
}

bool has_problem(const VerifyReport& r, const std::string& a, const std::string& b = "") {
  for (auto& p : r.problems)
    if (p.find(a) != std::string::npos && p.find(b) != std::string::npos) return true;
  return false;
}
std::string all_problems(const VerifyReport& r) {
  std::string s;
  for (auto& p : r.problems) s += p + "\n";
  return s;
}

/// A committed store holding the two-chunk square.
void make_two_chunk_store(const std::string& path, const TwoChunks& t = TwoChunks()) {
  Store s = Store::create(path);
  s.write_chunk(t.c0);
  s.write_chunk(t.c1);
  s.commit();
}

// ------------------------------------------------------------------ chunk file container

TEST(ChunkFile, SectionsRoundTripWithFilters) {
  std::vector<uint32_t> idx(10000);
  for (size_t i = 0; i < idx.size(); ++i) idx[i] = static_cast<uint32_t>(i * 3 + (i % 7));
  idx[5] = 0xffffffffu;  // "none" survives the delta filter
  std::vector<uint64_t> ids(5000);
  for (size_t i = 0; i < ids.size(); ++i) ids[i] = (uint64_t(1) << 63) | (i * 11);
  std::vector<int32_t> neg = {-5, 7, std::numeric_limits<int32_t>::min(), 0,
                              std::numeric_limits<int32_t>::max()};
  std::vector<double> d = {0.1, -0.0, 1e-310, std::numeric_limits<double>::infinity()};
  std::mt19937 rng(3);
  std::vector<uint8_t> noise(777);
  for (auto& b : noise) b = static_cast<uint8_t>(rng());

  ChunkFileWriter w(42);
  w.add_array("idx", SectionType::U32, idx, kFilterDelta | kFilterShuffle);
  w.add_array("ids", SectionType::U64, ids, kFilterDelta);
  w.add_array("neg", SectionType::I32, neg, kFilterDelta | kFilterShuffle);
  w.add("d", SectionType::F64, 2, d.data(), 2, kFilterShuffle, "aux!");
  w.add("noise", SectionType::Bytes, 1, noise.data(), noise.size());
  w.add("empty", SectionType::U32, 1, nullptr, 0, kFilterDelta);
  EXPECT_THROW(w.add_array("idx", SectionType::U32, idx), InvalidArgument);
  std::vector<uint8_t> file = w.finish();

  ChunkFileReader r(file, "f.bin", 42);
  ASSERT_EQ(r.sections().size(), 6u);
  EXPECT_EQ(r.read_array<uint32_t>("idx", SectionType::U32), idx);
  EXPECT_EQ(r.read_array<uint64_t>("ids", SectionType::U64), ids);
  EXPECT_EQ(r.read_array<int32_t>("neg", SectionType::I32), neg);
  auto dd = r.read_array<Vec2>("d", SectionType::F64, 2, 2);
  EXPECT_EQ(0, std::memcmp(dd.data(), d.data(), 32));
  EXPECT_EQ(r.find("d")->aux, "aux!");
  EXPECT_EQ(r.read(*r.find("noise")), noise);
  EXPECT_TRUE(r.read(*r.find("empty")).empty());
  // Compressible arrays are compressed; random bytes are stored as they are.
  EXPECT_EQ(r.find("idx")->codec, SectionCodec::Lz4);
  EXPECT_LT(r.find("idx")->stored_size, r.find("idx")->raw_size / 4);
  EXPECT_EQ(r.find("noise")->codec, SectionCodec::Raw);
  EXPECT_THROW(r.read_array<uint32_t>("missing", SectionType::U32), CorruptError);
  EXPECT_THROW(r.read_array<uint32_t>("ids", SectionType::U32), CorruptError);
  // The wrong chunk id is refused.
  try {
    ChunkFileReader bad(file, "f.bin", 41);
    ADD_FAILURE();
  } catch (const CorruptError& e) {
    EXPECT_EQ(e.section(), "header");
  }
}

// ------------------------------------------------------------------ chunk codec

TEST(ChunkCodec, RoundTripFloat32Exact) {
  TwoChunks t;
  for (const Chunk* c : {&t.c0, &t.c1}) {
    Chunk d = round_trip(*c);
    expect_same_chunk(*c, d);
    // Float32 positions are stored as float32.
    ChunkFileReader r(encode_chunk(*c), "mem", c->id);
    EXPECT_EQ(r.find("positions")->type, SectionType::F32);
  }
}

TEST(ChunkCodec, RoundTripFloat64Georeferenced) {
  TwoChunks t(0, true);
  for (Vec3& p : t.c0.mesh.positions()) p += Vec3(4512345.123456789, 5321987.987654321, 312.5);
  t.c0.mesh.set_precision(Precision::Float64);
  Chunk d = round_trip(t.c0);
  expect_same_chunk(t.c0, d);
  EXPECT_EQ(d.mesh.position(d.mesh.vertex_handle(0))[0], 4512345.123456789);
  ChunkFileReader r(encode_chunk(t.c0), "mem", 0);
  EXPECT_EQ(r.find("positions")->type, SectionType::F64);
}

TEST(ChunkCodec, Float32PrecisionWithNonFloatValuesKeepsDoubles) {
  // A float32 mesh whose positions were moved in double precision must not lose bits.
  TwoChunks t;
  t.c0.mesh.position(t.c0.mesh.vertex_handle(1)) = Vec3(0.1, 1.0 / 3.0, 1e-40);
  Chunk d = round_trip(t.c0);
  expect_same_chunk(t.c0, d);
  EXPECT_EQ(d.mesh.precision(), Precision::Float32);
}

TEST(ChunkCodec, EmptyChunkIsolatedVerticesPolygonsAndMetadata) {
  Chunk empty(5);
  expect_same_chunk(empty, round_trip(empty));

  Chunk c(9);
  HalfedgeMesh& m = c.mesh;
  Vertex v[6];
  for (int i = 0; i < 6; ++i) v[i] = m.add_vertex(Vec3(i, i * i, 0));
  m.add_quad(v[0], v[1], v[2], v[3]);
  m.add_face({v[0], v[3], v[4]});
  // v[5] stays isolated
  c.global_ids = {5, 4, 3, 2, 1, local_global_id(9, 5)};
  m.metadata().comments = {"scanned 2024", "ünïcode"};
  m.metadata().source_format = "ply-binary-le";
  m.metadata().vertex_attributes.push_back({"color", 3, ScalarType::UInt8, {"r", "g", "b"}, 255});
  add_all_properties(m);
  Chunk d = round_trip(c);
  expect_same_chunk(c, d);
  EXPECT_TRUE(d.mesh.is_isolated(d.mesh.vertex_handle(5)));
  EXPECT_EQ(d.mesh.metadata().vertex_attributes.at(0).file_names[2], "b");
}

TEST(ChunkCodec, RejectsGarbageAndUnstorableProperties) {
  TwoChunks t;
  Chunk g = t.c0;
  g.mesh.delete_face(g.mesh.face_handle(0));
  EXPECT_THROW(encode_chunk(g), InvalidArgument);
  Chunk o = t.c1;
  o.mesh.add_vertex_property<uint8_t>("flags");
  EXPECT_THROW(encode_chunk(o), InvalidArgument);
  Chunk w = t.c1;
  w.global_ids.pop_back();
  EXPECT_THROW(encode_chunk(w), InvalidArgument);
}

TEST(ChunkCodec, RawConnectivityImportValidates) {
  TwoChunks t(0, false);
  MeshConnectivity c = t.c0.mesh.export_connectivity();
  {
    HalfedgeMesh m;
    MeshConnectivity x = c;
    x.halfedge_prev.clear();
    m.import_connectivity(x);
    EXPECT_TRUE(m.check_topology().ok());
    EXPECT_EQ(m.export_connectivity().halfedge_prev, c.halfedge_prev);
    EXPECT_THROW(m.import_connectivity(x), InvalidArgument);  // not empty
  }
  auto expect_bad = [](MeshConnectivity x) {
    HalfedgeMesh m;
    EXPECT_THROW(m.import_connectivity(x), InvalidArgument);
    EXPECT_EQ(m.vertices_size(), 0u);
  };
  MeshConnectivity x = c;
  x.halfedge_vertex[0] = 99;
  expect_bad(x);
  x = c;
  x.halfedge_next[1] = x.halfedge_next[0];  // not a permutation
  expect_bad(x);
  x = c;
  x.face_halfedge[0] = Handle::kInvalidIndex;
  expect_bad(x);
  x = c;
  x.halfedge_face.pop_back();
  expect_bad(x);
}

TEST(ChunkCodec, MemoryBytesCountsMeshIdsAndSeams) {
  TwoChunks t;
  EXPECT_GE(t.c0.memory_bytes(), t.c0.mesh.memory_bytes() + 3 * sizeof(uint64_t));
  Chunk big = grid_chunk(0, 64, Precision::Float32);
  EXPECT_GT(big.memory_bytes(), big.mesh.vertices_size() * (sizeof(Vec3) + 8));
}

TEST(ChunkCodec, LargeChunkRoundTrip) {
  // ~131k faces, the size of a typical chunk (bench/bench_synth_codec measures its speed).
  for (Precision p : {Precision::Float32, Precision::Float64}) {
    Chunk c = grid_chunk(3, 256, p);
    auto n = c.mesh.vertex_property<Vec3>("normal");
    for (size_t i = 0; i < c.mesh.vertices_size(); ++i)
      n[i] = to_float(Vec3(0, std::sin(i * 1e-3), 1));
    ASSERT_EQ(c.mesh.n_faces(), 131072u);
    uint64_t raw = 0;
    std::vector<uint8_t> file = encode_chunk(c, &raw);
    EXPECT_LT(file.size(), raw);  // a grid compresses
    Chunk d = decode_chunk(file, "big.bin", 3);
    expect_same_chunk(c, d);
  }
}

// ------------------------------------------------------------------ corruption

TEST(ChunkCorruption, FlippedByteAnywhereIsNamed) {
  TwoChunks t;
  const std::vector<uint8_t> file = encode_chunk(t.c1);
  ChunkFileReader r(file, "test.bin", 1);
  int tested = 0;
  // In each section body (start, middle, end).
  for (const SectionInfo& s : r.sections()) {
    if (s.stored_size == 0) continue;
    for (uint64_t off : {s.offset, s.offset + s.stored_size / 2, s.offset + s.stored_size - 1}) {
      std::vector<uint8_t> b = file;
      b[off] ^= 0x20;
      expect_corrupt(b, 1, s.name, "flip in section " + s.name);
      ++tested;
    }
  }
  EXPECT_GT(tested, 60);
  // In the header.
  for (size_t off : {0, 9, 13, 20}) {
    std::vector<uint8_t> b = file;
    b[off] ^= 0x01;
    expect_corrupt(b, 1, "header", "flip in header at " + std::to_string(off));
  }
  // In the directory.
  uint64_t dir_offset;
  std::memcpy(&dir_offset, file.data() + file.size() - kChunkFooterBytes, 8);
  const uint64_t dir_end = file.size() - kChunkFooterBytes;
  for (uint64_t off :
       {dir_offset, dir_offset + 1, dir_offset + 7, (dir_offset + dir_end) / 2, dir_end - 1}) {
    std::vector<uint8_t> b = file;
    b[off] ^= 0x80;
    expect_corrupt(b, 1, "directory", "flip in directory at " + std::to_string(off));
  }
  // In the footer: every byte.
  for (size_t k = 0; k < kChunkFooterBytes; ++k) {
    std::vector<uint8_t> b = file;
    b[file.size() - kChunkFooterBytes + k] ^= 0x04;
    expect_corrupt(b, 1, "footer", "flip in footer byte " + std::to_string(k));
  }
}

TEST(ChunkCorruption, TruncatedFileIsNamed) {
  TwoChunks t;
  const std::vector<uint8_t> file = encode_chunk(t.c0);
  for (size_t len : {size_t(0), size_t(10), size_t(24), size_t(63), file.size() / 3,
                     file.size() / 2, file.size() - kChunkFooterBytes, file.size() - 1}) {
    std::vector<uint8_t> b(file.begin(), file.begin() + len);
    expect_corrupt(b, 0, "footer", "truncated to " + std::to_string(len));
  }
  // Bytes appended after the footer are found too.
  std::vector<uint8_t> b = file;
  b.push_back(0);
  expect_corrupt(b, 0, "footer", "appended byte");
}

/// Recompute the directory and footer checksums of a chunk file image whose directory was
/// edited (layout in ooc/store/chunk_file.h).
void rechecksum_directory(std::vector<uint8_t>& b) {
  uint8_t* f = b.data() + b.size() - kChunkFooterBytes;
  uint64_t dir_offset, dir_size;
  std::memcpy(&dir_offset, f, 8);
  std::memcpy(&dir_size, f + 8, 8);
  const uint64_t dir_sum = xxhash64(b.data() + dir_offset, dir_size);
  std::memcpy(f + 16, &dir_sum, 8);
  const uint64_t footer_sum = xxhash64(f, 24);
  std::memcpy(f + 24, &footer_sum, 8);
}

TEST(ChunkFile, EmptySectionWithFiltersReadsEmpty) {
  // The writer stores empty sections unfiltered; a directory that gives one filters anyway
  // is read without unfiltering zero bytes through null buffers (UBSan: pointer arithmetic on
  // null).
  ChunkFileWriter w(7);
  w.add("e", SectionType::U32, 1, nullptr, 0);
  std::vector<uint8_t> file = w.finish();
  uint64_t dir_offset;
  std::memcpy(&dir_offset, file.data() + file.size() - kChunkFooterBytes, 8);
  file[dir_offset + 4 + 2 + 1 + 2] =
      kFilterDelta | kFilterShuffle;  // u32 count, u16 + "e", type, comps
  rechecksum_directory(file);
  ChunkFileReader r(file, "e.bin", 7);
  ASSERT_EQ(r.find("e")->filter, kFilterDelta | kFilterShuffle);
  EXPECT_TRUE(r.read(*r.find("e")).empty());
  EXPECT_TRUE(r.read_array<uint32_t>("e", SectionType::U32, 1, 0).empty());
}

TEST(ChunkCodec, SeamIndicesOutOfTheMeshAreCorrupt) {
  // Checksums hold, the seam tables name local elements the chunk does not have: decoding
  // refuses them (they would index the chunk's arrays) naming the section.
  {
    TwoChunks t;
    t.c0.seams.vertex_local[1] = 3;  // the chunk has vertices 0..2
    expect_corrupt(encode_chunk(t.c0), 0, "seams.vertex_local", "seam vertex out of range");
  }
  {
    TwoChunks t;
    t.c1.seams.border_halfedge[0] = 6;  // the chunk has halfedges 0..5
    expect_corrupt(encode_chunk(t.c1), 1, "seams.border_halfedge", "border halfedge out of range");
  }
}

// ------------------------------------------------------------------ manifest

Manifest full_manifest() {
  Manifest m;
  m.generation = 17;
  m.precision = Precision::Float64;
  m.bbox.add(Vec3(0.1, -1.0 / 3.0, 1e-310));
  m.bbox.add(Vec3(4512345.123456789, 1e300, -0.0));
  m.vertices = 123456789012ull;
  m.faces = 2;
  m.edges = 3;
  m.boundary_edges = 4;
  m.seam_vertices = 5;
  FileMetadata& s = m.source;
  s.comments = {"a comment", "quote \" and \\ and tab\t"};
  s.obj_info = {"info"};
  s.mtllibs = {"scan.mtl"};
  s.materials = {"stone", "wood"};
  s.stl_header = std::string("solid \x01\x7f bin", 13);
  s.source_format = "ply-binary-be";
  s.face_count_type = ScalarType::UInt16;
  s.face_index_type = ScalarType::UInt32;
  s.vertex_attributes = {{"color", 4, ScalarType::UInt8, {"red", "green", "blue", "alpha"}, 255},
                         {"quality", 1, ScalarType::Float64, {"quality"}, 0}};
  s.face_attributes = {{"material", 1, ScalarType::Int32, {"material"}, 0}};
  s.corner_attributes = {{"texcoord", 2, ScalarType::Float32, {"u", "v"}, 0.1}};
  m.import_report = {{"input_vertices", 99}, {"split_vertices", 0}, {"huge", UINT64_MAX}};
  m.partition = {{0, 0.30000000000000004, 1, 2, -1}, {-1, 0, -1, -1, 0}, {-1, 0, -1, -1, 1}};
  ChunkInfo c;
  c.id = 0;
  c.file = "chunks/c000000_g17.bin";
  c.file_bytes = 1234;
  c.raw_bytes = 5678;
  c.checksum = 0xfedcba9876543210ull;
  c.bounds.add(Vec3(1, 2, 3));
  c.vertices = 10, c.owned_vertices = 9, c.faces = 8, c.edges = 7, c.owned_edges = 6;
  c.boundary_edges = 5, c.seam_vertices = 4, c.border_halfedges = 3;
  m.chunks.push_back(c);
  c.id = 1;
  c.checksum = UINT64_MAX;
  c.bounds = BBox();  // empty: infinities
  m.chunks.push_back(c);
  m.properties = {{ElementKind::Vertex, "normal", PropertyType::Vec3},
                  {ElementKind::Face, "material", PropertyType::Int},
                  {ElementKind::Halfedge, "uv", PropertyType::Vec2},
                  {ElementKind::Edge, "crease", PropertyType::Double}};
  m.selections = {{"lasso 1", ElementKind::Face, "chunks/sel_lasso_1_00ff_g3.bin", 120, 77}};
  LodLevel fine, coarse;
  fine.faces = 16, fine.vertices = 20, fine.error = 0;
  fine.chunks = m.chunks;
  fine.chunks[0].file = "chunks/l0_c000000_g17.bin";
  fine.chunks[1].file = "chunks/l0_c000001_g17.bin";
  fine.parent = {0, 0};
  fine.chunk_error = {0.0, 0.0};
  coarse.faces = 8, coarse.vertices = 9, coarse.error = 0.1;
  coarse.chunks = {m.chunks[0]};
  coarse.chunks[0].file = "chunks/l1_c000000_g17.bin";
  coarse.chunk_error = {0.30000000000000004};
  m.lod = {fine, coarse};
  return m;
}

bool same_bits(double a, double b) {
  return std::memcmp(&a, &b, sizeof a) == 0;
}
void expect_same_bbox(const BBox& a, const BBox& b) {
  for (int k = 0; k < 3; ++k) {
    EXPECT_TRUE(same_bits(a.min[k], b.min[k])) << a.min[k] << " " << b.min[k];
    EXPECT_TRUE(same_bits(a.max[k], b.max[k])) << a.max[k] << " " << b.max[k];
  }
}
void expect_same_attrs(const std::vector<AttributeSpec>& a, const std::vector<AttributeSpec>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].name, b[i].name);
    EXPECT_EQ(a[i].components, b[i].components);
    EXPECT_EQ(a[i].file_type, b[i].file_type);
    EXPECT_EQ(a[i].file_names, b[i].file_names);
    EXPECT_TRUE(same_bits(a[i].normalize, b[i].normalize));
  }
}

TEST(Manifest, JsonRoundTripEveryField) {
  const Manifest a = full_manifest();
  const Manifest b = manifest_from_json(manifest_to_json(a), "manifest.json");
  EXPECT_EQ(b.format_version, kStoreFormatVersion);
  EXPECT_EQ(b.generation, a.generation);
  EXPECT_EQ(b.precision, a.precision);
  expect_same_bbox(a.bbox, b.bbox);
  EXPECT_EQ(b.vertices, a.vertices);
  EXPECT_EQ(b.faces, a.faces);
  EXPECT_EQ(b.edges, a.edges);
  EXPECT_EQ(b.boundary_edges, a.boundary_edges);
  EXPECT_EQ(b.seam_vertices, a.seam_vertices);
  EXPECT_EQ(b.source.comments, a.source.comments);
  EXPECT_EQ(b.source.obj_info, a.source.obj_info);
  EXPECT_EQ(b.source.mtllibs, a.source.mtllibs);
  EXPECT_EQ(b.source.materials, a.source.materials);
  EXPECT_EQ(b.source.stl_header, a.source.stl_header);
  EXPECT_EQ(b.source.source_format, a.source.source_format);
  EXPECT_EQ(b.source.face_count_type, a.source.face_count_type);
  EXPECT_EQ(b.source.face_index_type, a.source.face_index_type);
  expect_same_attrs(a.source.vertex_attributes, b.source.vertex_attributes);
  expect_same_attrs(a.source.face_attributes, b.source.face_attributes);
  expect_same_attrs(a.source.corner_attributes, b.source.corner_attributes);
  EXPECT_EQ(b.import_report, a.import_report);
  ASSERT_EQ(b.partition.size(), a.partition.size());
  for (size_t i = 0; i < a.partition.size(); ++i) {
    EXPECT_EQ(b.partition[i].axis, a.partition[i].axis);
    EXPECT_TRUE(same_bits(b.partition[i].split, a.partition[i].split));
    EXPECT_EQ(b.partition[i].left, a.partition[i].left);
    EXPECT_EQ(b.partition[i].right, a.partition[i].right);
    EXPECT_EQ(b.partition[i].chunk, a.partition[i].chunk);
  }
  ASSERT_EQ(b.chunks.size(), a.chunks.size());
  for (size_t i = 0; i < a.chunks.size(); ++i) {
    const ChunkInfo &x = a.chunks[i], &y = b.chunks[i];
    EXPECT_EQ(y.id, x.id);
    EXPECT_EQ(y.file, x.file);
    EXPECT_EQ(y.file_bytes, x.file_bytes);
    EXPECT_EQ(y.raw_bytes, x.raw_bytes);
    EXPECT_EQ(y.checksum, x.checksum);
    expect_same_bbox(x.bounds, y.bounds);
    EXPECT_EQ(y.vertices, x.vertices);
    EXPECT_EQ(y.owned_vertices, x.owned_vertices);
    EXPECT_EQ(y.faces, x.faces);
    EXPECT_EQ(y.edges, x.edges);
    EXPECT_EQ(y.owned_edges, x.owned_edges);
    EXPECT_EQ(y.boundary_edges, x.boundary_edges);
    EXPECT_EQ(y.seam_vertices, x.seam_vertices);
    EXPECT_EQ(y.border_halfedges, x.border_halfedges);
  }
  EXPECT_TRUE(b.chunks[1].bounds.empty());
  ASSERT_EQ(b.properties.size(), a.properties.size());
  for (size_t i = 0; i < a.properties.size(); ++i) {
    EXPECT_EQ(b.properties[i].kind, a.properties[i].kind);
    EXPECT_EQ(b.properties[i].name, a.properties[i].name);
    EXPECT_EQ(b.properties[i].type, a.properties[i].type);
  }
  EXPECT_EQ(b.selections, a.selections);
  ASSERT_EQ(b.lod.size(), a.lod.size());
  for (size_t k = 0; k < a.lod.size(); ++k) {
    EXPECT_EQ(b.lod[k].faces, a.lod[k].faces);
    EXPECT_EQ(b.lod[k].vertices, a.lod[k].vertices);
    EXPECT_TRUE(same_bits(b.lod[k].error, a.lod[k].error));
    EXPECT_EQ(b.lod[k].parent, a.lod[k].parent);
    ASSERT_EQ(b.lod[k].chunk_error.size(), a.lod[k].chunk_error.size());
    for (size_t i = 0; i < a.lod[k].chunk_error.size(); ++i)
      EXPECT_TRUE(same_bits(b.lod[k].chunk_error[i], a.lod[k].chunk_error[i]));
    ASSERT_EQ(b.lod[k].chunks.size(), a.lod[k].chunks.size());
    for (size_t i = 0; i < a.lod[k].chunks.size(); ++i) {
      EXPECT_EQ(b.lod[k].chunks[i].file, a.lod[k].chunks[i].file);
      EXPECT_EQ(b.lod[k].chunks[i].checksum, a.lod[k].chunks[i].checksum);
      EXPECT_EQ(b.lod[k].chunks[i].faces, a.lod[k].chunks[i].faces);
    }
  }
  // The checksum is a hex string.
  EXPECT_NE(manifest_to_json(a).find("\"fedcba9876543210\""), std::string::npos);
  // Writing again gives the same text.
  EXPECT_EQ(manifest_to_json(b), manifest_to_json(a));
}

TEST(Manifest, LevelsOfDetailAreOptionalAndMustHangTogether) {
  Manifest m = full_manifest();
  m.lod.clear();
  const std::string plain = manifest_to_json(m);
  EXPECT_EQ(plain.find("\"lod\""), std::string::npos);  // (as a store without levels was)
  EXPECT_TRUE(manifest_from_json(plain, "m.json").lod.empty());
  auto expect_bad = [&](Manifest bad, const std::string& says) {
    try {
      manifest_from_json(manifest_to_json(bad), "s.mps/manifest.json");
      ADD_FAILURE() << says;
    } catch (const FormatError& e) {
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
      EXPECT_EQ(e.file(), "s.mps/manifest.json");
    }
  };
  Manifest bad = full_manifest();
  bad.lod[0].parent = {0, 1};  // the coarser level has one chunk
  expect_bad(bad, "'lod[0]': names parent 1 of 1 chunks");
  bad = full_manifest();
  bad.lod[0].parent = {0};
  expect_bad(bad, "'lod[0]': has 1 parents for 2 chunks");
  bad = full_manifest();
  bad.lod[1].parent = {0};  // the last level has none
  expect_bad(bad, "'lod[1]': has 1 parents for 1 chunks");
  bad = full_manifest();
  bad.lod[1].chunk_error = {};
  expect_bad(bad, "'lod[1].chunk_error': has 0 entries for 1 chunks");
}

TEST(Manifest, NewerVersionMissingKeysAndBadJson) {
  std::string text = manifest_to_json(full_manifest());
  const std::string key = "\"format_version\": 1";
  ASSERT_NE(text.find(key), std::string::npos);
  std::string newer = text;
  newer.replace(newer.find(key), key.size(), "\"format_version\": 2");
  try {
    manifest_from_json(newer, "s.mps/manifest.json");
    ADD_FAILURE();
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find("store format version 2 is newer than this MeshPipe "
                                         "(reads up to 1); upgrade MeshPipe"),
              std::string::npos)
        << e.what();
    EXPECT_EQ(e.file(), "s.mps/manifest.json");
  }
  auto expect_missing = [&](const std::string& k, const std::string& named) {
    std::string t = text;
    size_t p = t.find("\"" + k + "\"");
    ASSERT_NE(p, std::string::npos) << k;
    t.replace(p, k.size() + 2, "\"renamed_" + k + "\"");
    try {
      manifest_from_json(t, "m.json");
      ADD_FAILURE() << k;
    } catch (const FormatError& e) {
      EXPECT_NE(std::string(e.what()).find("missing key '" + named + "'"), std::string::npos)
          << e.what();
    }
  };
  expect_missing("generation", "generation");
  expect_missing("checksum", "chunks[0].checksum");
  expect_missing("file_names", "source.vertex_attributes[0].file_names");
  expect_missing("split", "partition[0].split");
  EXPECT_THROW(manifest_from_json("{\"format_version\": 1,", "m.json"), FormatError);
  EXPECT_THROW(manifest_from_json("[]", "m.json"), FormatError);
}

TEST(Manifest, NumberBeyondTheDoubleRangeIsBadJson) {
  // nlohmann reports it as out_of_range, not parse_error: it is a FormatError with its byte
  // offset like any malformed JSON, for the manifest and for a chunk's metadata section.
  const std::string text = "{\"format_version\": 1e400}";
  for (int metadata = 0; metadata < 2; ++metadata) {
    try {
      if (metadata)
        file_metadata_from_json(text, "c.bin");
      else
        manifest_from_json(text, "m.json");
      ADD_FAILURE() << "no FormatError";
    } catch (const FormatError& e) {
      EXPECT_EQ(e.file(), metadata ? "c.bin" : "m.json");
      EXPECT_EQ(e.where(), "byte 24");
      EXPECT_NE(std::string(e.what()).find("not valid JSON"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("1e400"), std::string::npos) << e.what();
    }
  }
}

// ------------------------------------------------------------------ store

TEST(Store, CreateWriteCommitOpenRead) {
  TempDir dir("basic");
  TwoChunks t;
  {
    Store s = Store::create(dir.path);
    EXPECT_EQ(s.manifest().generation, 0u);
    EXPECT_TRUE(fs::exists(dir.path + "/manifest.json"));
    s.staged().precision = Precision::Float32;
    s.staged().faces = 2;
    s.staged().import_report["input_faces"] = 2;
    ChunkInfo i0 = s.write_chunk(t.c0);
    ChunkInfo i1 = s.write_chunk(t.c1);
    EXPECT_EQ(i0.file, "chunks/c000000_g1.bin");
    EXPECT_EQ(i1.file, "chunks/c000001_g1.bin");
    EXPECT_EQ(i0.faces, 1u);
    EXPECT_EQ(i0.vertices, 3u);
    EXPECT_EQ(i0.owned_vertices, 3u);
    EXPECT_EQ(i1.owned_vertices, 1u);  // a and c are owned by chunk 0
    EXPECT_EQ(i0.edges, 3u);
    EXPECT_EQ(i0.owned_edges, 3u);  // the diagonal counts in the lower chunk id
    EXPECT_EQ(i1.owned_edges, 2u);
    EXPECT_EQ(i0.boundary_edges, 2u);
    EXPECT_EQ(i0.seam_vertices, 2u);
    EXPECT_EQ(i0.border_halfedges, 1u);
    EXPECT_EQ(i0.file_bytes, fs::file_size(dir.path + "/" + i0.file));
    // Staged chunks are readable before the commit.
    expect_same_chunk(t.c0, s.read_chunk(0));
    s.commit();
    EXPECT_EQ(s.manifest().generation, 1u);
    EXPECT_THROW(s.read_chunk(2), InvalidArgument);
  }
  Store s = Store::open(dir.path);
  EXPECT_EQ(s.manifest().generation, 1u);
  EXPECT_EQ(s.manifest().faces, 2u);
  EXPECT_EQ(s.manifest().import_report.at("input_faces"), 2u);
  ASSERT_EQ(s.manifest().chunks.size(), 2u);
  expect_same_chunk(t.c0, s.read_chunk(0));
  expect_same_chunk(t.c1, s.read_chunk(1));
  VerifyReport v = verify_store(dir.path);
  EXPECT_TRUE(v.ok()) << all_problems(v);
  EXPECT_EQ(v.chunks_checked, 2u);
  EXPECT_GT(v.bytes_checked, 0u);

  // Creating over a non-empty directory and opening a non-store fail with IoError.
  EXPECT_THROW(Store::create(dir.path), IoError);
  TempDir none("none");
  EXPECT_THROW(Store::open(none.path), IoError);
  EXPECT_THROW(verify_store(none.path), IoError);
  fs::create_directories(none.path);
  EXPECT_THROW(Store::open(none.path), IoError);
}

TEST(Store, GenerationsAndGarbageCollection) {
  TempDir dir("gen");
  TwoChunks g1(1), g2(2), g3(3);
  Store s = Store::create(dir.path);
  s.write_chunk(g1.c0);
  s.write_chunk(g1.c1);
  s.commit();  // generation 1
  s.write_chunk(g2.c0);
  EXPECT_EQ(s.manifest().chunks[0].file, "chunks/c000000_g2.bin");
  EXPECT_EQ(s.manifest().chunks[1].file, "chunks/c000001_g1.bin");
  // Staged files survive a collection before the commit.
  EXPECT_EQ(s.collect_garbage(), 0u);
  s.commit();  // generation 2: chunk 0 new, chunk 1 unchanged
  EXPECT_EQ(s.manifest().generation, 2u);
  EXPECT_TRUE(fs::exists(dir.path + "/chunks/c000000_g1.bin"));
  // A stale temporary from a crashed writer.
  write_text(dir.path + "/chunks/c000001_g3.bin.123.0.tmp", "partial");
  write_text(dir.path + "/manifest.json.tmp", "{partial");
  {
    Store o = Store::open(dir.path);  // ignores the temporaries
    EXPECT_EQ(o.manifest().generation, 2u);
    expect_same_chunk(g2.c0, o.read_chunk(0));
    expect_same_chunk(g1.c1, o.read_chunk(1));
  }
  EXPECT_EQ(s.collect_garbage(), 3u);
  EXPECT_FALSE(fs::exists(dir.path + "/chunks/c000000_g1.bin"));
  EXPECT_FALSE(fs::exists(dir.path + "/manifest.json.tmp"));
  EXPECT_TRUE(fs::exists(dir.path + "/chunks/c000001_g1.bin"));
  s.write_chunk(g3.c0);
  s.write_chunk(g3.c1);
  s.commit();  // generation 3
  EXPECT_EQ(s.collect_garbage(), 2u);
  Store o = Store::open(dir.path);
  EXPECT_EQ(o.manifest().generation, 3u);
  expect_same_chunk(g3.c0, o.read_chunk(0));
  expect_same_chunk(g3.c1, o.read_chunk(1));
  std::vector<std::string> files;
  for (auto& e : fs::directory_iterator(dir.path + "/chunks"))
    files.push_back(e.path().filename().string());
  std::sort(files.begin(), files.end());
  EXPECT_EQ(files, (std::vector<std::string>{"c000000_g3.bin", "c000001_g3.bin"}));
  EXPECT_TRUE(verify_store(dir.path).ok());
}

TEST(Store, ConcurrentReadsAndWrites) {
  TempDir dir("threads");
  Store s = Store::create(dir.path);
  const int kThreads = 4, kPerThread = 3;
  std::vector<Chunk> chunks;
  for (int i = 0; i < kThreads * kPerThread; ++i)
    chunks.push_back(grid_chunk(static_cast<uint32_t>(i), 8, Precision::Float32, i + 1));
  s.write_chunk(chunks[0]);
  std::vector<std::thread> th;
  std::atomic<int> failures{0};
  for (int t = 0; t < kThreads; ++t)
    th.emplace_back([&, t] {
      try {
        for (int k = 0; k < kPerThread; ++k) {
          const Chunk& c = chunks[t * kPerThread + k];
          if (c.id != 0) s.write_chunk(c);
          Chunk back = s.read_chunk(c.id);
          Chunk first = s.read_chunk(0);  // read by every thread at once
          if (back.mesh.positions() != c.mesh.positions() || back.global_ids != c.global_ids ||
              first.global_ids != chunks[0].global_ids)
            ++failures;
        }
      } catch (const std::exception& e) {
        std::cerr << e.what() << "\n";
        ++failures;
      }
    });
  for (auto& x : th) x.join();
  EXPECT_EQ(failures.load(), 0);
  s.commit();
  Store o = Store::open(dir.path);
  ASSERT_EQ(o.manifest().chunks.size(), chunks.size());
  for (auto& c : chunks) expect_same_chunk(c, o.read_chunk(c.id));
  VerifyReport v = verify_store(dir.path);
  EXPECT_TRUE(v.ok()) << all_problems(v);
}

TEST(Store, CorruptChunkFileIsNamedByReadAndVerify) {
  TempDir dir("corrupt");
  make_two_chunk_store(dir.path);
  Store s = Store::open(dir.path);
  const std::string file = dir.path + "/" + s.manifest().chunks[1].file;
  const std::vector<uint8_t> good = read_bytes(file);
  ChunkFileReader r(good, file, 1);
  const SectionInfo* pos = r.find("positions");
  ASSERT_NE(pos, nullptr);

  // A flipped byte in the positions section.
  std::vector<uint8_t> b = good;
  b[pos->offset + 1] ^= 0xff;
  write_bytes(file, b);
  try {
    s.read_chunk(1);
    ADD_FAILURE();
  } catch (const CorruptError& e) {
    EXPECT_EQ(e.chunk(), 1u);
    EXPECT_EQ(e.section(), "positions");
    EXPECT_NE(std::string(e.what()).find("chunk 1 section 'positions'"), std::string::npos);
  }
  VerifyReport v = verify_store(dir.path);
  EXPECT_FALSE(v.ok());
  EXPECT_TRUE(has_problem(v, "chunk 1 section 'positions'", "checksum")) << all_problems(v);
  EXPECT_TRUE(has_problem(v, "chunk 1 section 'file'")) << all_problems(v);
  EXPECT_FALSE(has_problem(v, "chunk 0 ")) << all_problems(v);

  // Two bad sections are both reported.
  const SectionInfo* prop = r.find("face:material");
  ASSERT_NE(prop, nullptr);
  b[prop->offset] ^= 0x01;
  write_bytes(file, b);
  v = verify_store(dir.path);
  EXPECT_TRUE(has_problem(v, "chunk 1 section 'positions'")) << all_problems(v);
  EXPECT_TRUE(has_problem(v, "chunk 1 section 'face:material'")) << all_problems(v);

  // A flipped byte in the directory, then a truncated file.
  b = good;
  b[good.size() - kChunkFooterBytes - 3] ^= 0x10;
  write_bytes(file, b);
  EXPECT_THROW(s.read_chunk(1), CorruptError);
  v = verify_store(dir.path);
  EXPECT_TRUE(has_problem(v, "chunk 1 section 'directory'")) << all_problems(v);
  b.assign(good.begin(), good.begin() + good.size() / 2);
  write_bytes(file, b);
  try {
    s.read_chunk(1);
    ADD_FAILURE();
  } catch (const CorruptError& e) {
    EXPECT_EQ(e.section(), "footer");
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
  }
  v = verify_store(dir.path);
  EXPECT_TRUE(has_problem(v, "chunk 1 section 'footer'", "truncated")) << all_problems(v);

  // A missing file.
  fs::remove(file);
  EXPECT_THROW(s.read_chunk(1), CorruptError);
  v = verify_store(dir.path);
  EXPECT_TRUE(has_problem(v, "chunk 1 section 'file'")) << all_problems(v);

  // Restored: clean again.
  write_bytes(file, good);
  v = verify_store(dir.path);
  EXPECT_TRUE(v.ok()) << all_problems(v);
}

TEST(Store, NewerFormatVersionIsRejected) {
  TempDir dir("newer");
  make_two_chunk_store(dir.path);
  std::string text = read_text(dir.path + "/manifest.json");
  const std::string key = "\"format_version\": 1";
  ASSERT_NE(text.find(key), std::string::npos);
  text.replace(text.find(key), key.size(), "\"format_version\": 7");
  write_text(dir.path + "/manifest.json", text);
  try {
    Store::open(dir.path);
    ADD_FAILURE();
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find("store format version 7 is newer than this MeshPipe "
                                         "(reads up to 1); upgrade MeshPipe"),
              std::string::npos)
        << e.what();
  }
  VerifyReport v = verify_store(dir.path);
  EXPECT_TRUE(has_problem(v, "store format version 7 is newer")) << all_problems(v);
}

// ------------------------------------------------------------------ verify: seams

VerifyReport verify_with(const TwoChunks& t, const std::string& tag) {
  TempDir dir(tag);
  make_two_chunk_store(dir.path, t);
  return verify_store(dir.path);
}

TEST(VerifyStore, InconsistentSeamsAreReported) {
  {
    TwoChunks t;
    VerifyReport v = verify_with(t, "seam_ok");
    EXPECT_TRUE(v.ok()) << all_problems(v);
  }
  {  // The copies disagree on the owner of vertex c (global id 12).
    TwoChunks t;
    t.c1.seams.vertex_owner[1] = 1;
    VerifyReport v = verify_with(t, "seam_owner");
    EXPECT_TRUE(has_problem(v, "chunk 0 section 'seams.vertex_owner'", "global id 12"))
        << all_problems(v);
    EXPECT_TRUE(has_problem(v, "chunk 1 section 'seams.vertex_owner'")) << all_problems(v);
  }
  {  // The owner is a chunk that holds no copy.
    TwoChunks t;
    t.c0.seams.vertex_owner[0] = 5;
    VerifyReport v = verify_with(t, "seam_owner2");
    EXPECT_TRUE(has_problem(v, "chunk 0 section 'seams.vertex_owner'", "holds no copy"))
        << all_problems(v);
  }
  {  // Chunk 1 forgets its copy of vertex c.
    TwoChunks t;
    SeamTable& s = t.c1.seams;
    s.vertex_local.pop_back();
    s.vertex_global.pop_back();
    s.vertex_owner.pop_back();
    s.copy_offsets.pop_back();
    s.copy_chunks.pop_back();
    VerifyReport v = verify_with(t, "seam_copy");
    EXPECT_TRUE(has_problem(v, "chunk 0 section 'seams.copy_chunks'", "no seam vertex with"))
        << all_problems(v);
    EXPECT_TRUE(has_problem(v, "chunk 1 section 'seams.border_halfedge'", "no seam vertex"))
        << all_problems(v);
  }
  {  // Chunk 0 says a is also copied in chunk 1 and 2 (which does not exist).
    TwoChunks t;
    SeamTable& s = t.c0.seams;
    s.copy_chunks = {1, 2, 1};
    s.copy_offsets = {0, 2, 3};
    VerifyReport v = verify_with(t, "seam_unknown");
    EXPECT_TRUE(has_problem(v, "chunk 0 section 'seams.copy_chunks'", "unknown chunk 2"))
        << all_problems(v);
  }
  {  // A wrong global id on a seam vertex.
    TwoChunks t;
    t.c1.seams.vertex_global[0] = 11;
    VerifyReport v = verify_with(t, "seam_global");
    EXPECT_TRUE(has_problem(v, "chunk 1 section 'seams.vertex_global'")) << all_problems(v);
  }
  {  // The twin points at the wrong halfedge of the neighbour (its boundary side).
    TwoChunks t;
    t.c0.seams.twin_halfedge[0] ^= 1u;
    VerifyReport v = verify_with(t, "seam_twin");
    EXPECT_TRUE(has_problem(v, "chunk 0 section 'seams.twin_halfedge'")) << all_problems(v);
    EXPECT_TRUE(has_problem(v, "chunk 1 section 'seams.twin_halfedge'")) << all_problems(v);
  }
  {  // The twin joins other vertices: global ids swapped in chunk 1.
    TwoChunks t;
    std::swap(t.c1.global_ids[0], t.c1.global_ids[1]);
    std::swap(t.c1.seams.vertex_global[0], t.c1.seams.vertex_global[1]);
    VerifyReport v = verify_with(t, "seam_ends");
    EXPECT_TRUE(has_problem(v, "section 'seams.twin_halfedge'", "same vertices"))
        << all_problems(v);
  }
  {  // A border halfedge that is a face halfedge locally, and an unsorted table.
    TwoChunks t;
    t.c0.seams.border_halfedge[0] ^= 1u;
    std::swap(t.c1.seams.vertex_local[0], t.c1.seams.vertex_local[1]);
    std::swap(t.c1.seams.vertex_global[0], t.c1.seams.vertex_global[1]);
    VerifyReport v = verify_with(t, "seam_border");
    EXPECT_TRUE(has_problem(v, "chunk 0 section 'seams.border_halfedge'", "not a boundary"))
        << all_problems(v);
    EXPECT_TRUE(has_problem(v, "chunk 1 section 'seams.vertex_local'", "not sorted"))
        << all_problems(v);
  }
  {  // A manifest entry that does not describe its chunk.
    TempDir dir("entry");
    TwoChunks t;
    Store s = Store::create(dir.path);
    s.write_chunk(t.c0);
    s.write_chunk(t.c1);
    s.staged().chunks[1].faces = 5;
    s.commit();
    VerifyReport v = verify_store(dir.path);
    EXPECT_TRUE(has_problem(v, "chunk 1 section 'manifest entry'", "faces")) << all_problems(v);
  }
}

TEST(VerifyStore, ProgressAndCancel) {
  TempDir dir("progress");
  make_two_chunk_store(dir.path);
  std::vector<double> seen;
  VerifyReport v = verify_store(dir.path, [&](double f) {
    seen.push_back(f);
    return true;
  });
  EXPECT_TRUE(v.ok());
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.back(), 1.0);
  EXPECT_THROW(verify_store(dir.path, [](double) { return false; }), Cancelled);
}

// ------------------------------------------------------------------ crash safety

/// The chunks written for generation g: positions at z = g, so a reader can tell which
/// generation a chunk belongs to.
TwoChunks generation_chunks(uint64_t g) {
  return TwoChunks(static_cast<double>(g));
}

TEST(StoreCrash, SigkillAtRandomMomentsLeavesACommittedGeneration) {
  // tmpfs (when there is one) makes a commit cycle take microseconds, so the kills land in
  // every phase of it: chunk writes, renames, the manifest rename, garbage collection.
  std::string base = fs::is_directory("/dev/shm") ? "/dev/shm" : "";
  TempDir dir("crash", base);
  {
    Store s = Store::create(dir.path);
    TwoChunks t = generation_chunks(1);
    s.write_chunk(t.c0);
    s.write_chunk(t.c1);
    s.commit();
  }
  std::mt19937_64 rng(12345);
  std::uniform_real_distribution<double> log_us(std::log(5.0), std::log(30000.0));
  uint64_t last = 1;
  int advanced = 0;
  const int kKills = 40;
  for (int k = 0; k < kKills; ++k) {
    pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      try {
        Store s = Store::open(dir.path);
        for (;;) {
          const uint64_t g = s.manifest().generation + 1;
          TwoChunks t = generation_chunks(g);
          s.write_chunk(t.c0);
          s.write_chunk(t.c1);
          s.commit();
          if (g % 3 == 0) s.collect_garbage();
        }
      } catch (...) {
        _exit(3);
      }
    }
    if (k % 8 == 7) {
      // Now and then wait until the child has committed at least once (a slow build, e.g.
      // under sanitizers, may need longer than the random delays for a whole cycle).
      const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
      while (std::chrono::steady_clock::now() < until) {
        try {
          if (Store::open(dir.path).manifest().generation > last) break;
        } catch (const Error&) {
          ADD_FAILURE() << "the store did not open while the child was writing";
          break;
        }
        std::this_thread::sleep_for(std::chrono::microseconds(200));
      }
    }
    const auto delay = std::chrono::microseconds(static_cast<int64_t>(std::exp(log_us(rng))));
    std::this_thread::sleep_for(delay);
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFSIGNALED(status)) << "child exited on its own with " << WEXITSTATUS(status);

    Store s = Store::open(dir.path);
    const uint64_t g = s.manifest().generation;
    ASSERT_GE(g, last) << "kill " << k;
    if (g > last) ++advanced;
    last = g;
    ASSERT_EQ(s.manifest().chunks.size(), 2u);
    TwoChunks expect = generation_chunks(g);
    expect_same_chunk(expect.c0, s.read_chunk(0));
    expect_same_chunk(expect.c1, s.read_chunk(1));
    VerifyReport v = verify_store(dir.path);
    ASSERT_TRUE(v.ok()) << "kill " << k << " (delay " << delay.count() << " us):\n"
                        << all_problems(v);
  }
  std::cout << "[ crash    ] " << kKills << " kills, generation advanced across " << advanced
            << " of them, last generation " << last << "\n";
  EXPECT_GT(advanced, 0);
  // What the crashes left behind is collected.
  Store s = Store::open(dir.path);
  s.collect_garbage();
  size_t files = 0;
  for (auto& e : fs::directory_iterator(dir.path + "/chunks")) {
    (void)e;
    ++files;
  }
  EXPECT_EQ(files, 2u);
  EXPECT_TRUE(verify_store(dir.path).ok());
}

}  // namespace
