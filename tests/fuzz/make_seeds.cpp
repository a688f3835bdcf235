// Writes the seed corpora of the fuzz harnesses: `fuzz_seeds OUT [DATA]` fills OUT/ply,
// OUT/obj, OUT/stl, OUT/chunk, OUT/manifest and OUT/selection.
//
// The seeds are small inputs of the kinds the test suites read (tests/ooc/test_ply.cpp,
// test_obj.cpp, test_stl.cpp, test_store.cpp, tests/core/test_selection.cpp): text files
// written from the strings below, their binary encodings written by the project's own writers,
// a store imported from one of them (its manifest.json and chunk files), a chunk with a property
// of every type, and serialized bitsets. With DATA (e.g. ../shared/data), the first lines of
// every DATA/*.obj become OBJ seeds too (obj_head()).
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/selection.h"
#include "ooc/import/importer.h"
#include "ooc/io/obj_io.h"
#include "ooc/io/ply_io.h"
#include "ooc/io/stl_io.h"
#include "ooc/store/chunk_codec.h"

using namespace meshpipe;
namespace fs = std::filesystem;

namespace {

void write_file(const fs::path& path, const void* data, size_t size) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
  if (!out) throw IoError(path.string() + ": cannot write");
}
void write_file(const fs::path& path, const std::string& s) {
  write_file(path, s.data(), s.size());
}
void write_file(const fs::path& path, const std::vector<uint8_t>& b) {
  write_file(path, b.data(), b.size());
}
std::string read_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// ------------------------------------------------------------------ text seeds

const char* const kPly[] = {
    // a square of two triangles
    ("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
     "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n"
     "0 0 0\n1 0 0\n1 1 0\n0 1 0\n3 0 1 2\n3 0 2 3\n"),
    // comments, obj_info, normals, colors, texcoords, a face attribute, \r\n line ends
    ("ply\r\nformat ascii 1.0\r\ncomment made by hand\r\nobj_info scanner 7\r\n"
     "element vertex 4\r\nproperty double x\r\nproperty double y\r\nproperty double z\r\n"
     "property float nx\r\nproperty float ny\r\nproperty float nz\r\nproperty uchar red\r\n"
     "property uchar green\r\nproperty uchar blue\r\nproperty uchar alpha\r\nproperty float s\r\n"
     "property float t\r\nproperty float quality\r\nelement face 1\r\n"
     "property list uchar uint vertex_indices\r\nproperty int material\r\nend_header\r\n"
     "0 0 0 0 0 1 255 0 0 255 0 0 0.5\r\n1 0 0 0 0 1 0 255 0 128 1 0 1.5\r\n"
     "1 1 0 0 0 1 0 0 255 0 1 1 2.5\r\n0 1 0 0 0 1 10 20 30 40 0 1 3.5\r\n4 0 1 2 3 7\r\n"),
    // tristrips with restarts, an unknown element, vertex_index, a list property on vertices
    ("ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
     "property float z\nproperty list uchar float extra\nelement camera 1\nproperty float fov\n"
     "element tristrips 1\nproperty list int int vertex_indices\nend_header\n"
     "0 0 0 0\n1 0 0 1 2\n0 1 0 2 1 1\n1 1 0 0\n2 0 0 0\n60\n8 0 1 2 3 -1 1 3 4\n"),
    // face element with vertex_index and a skipped list, blank lines, integer values as 3.0
    ("ply\nformat ascii 1.0\nelement vertex 3\nproperty int x\nproperty short y\n"
     "property ushort z\nelement face 2\nproperty list ushort short vertex_index\n"
     "property list uchar float texcoord\nend_header\n\n0 0 0\n1.0 0 0\n\n0 1e0 0\n"
     "3 0 1 2 6 0 0 1 0 0 1\n2 0 1 0\n"),
    // lenient paths: a bad index, a non-finite coordinate
    ("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
     "property float z\nelement face 3\nproperty list uchar int vertex_indices\nend_header\n"
     "0 0 0\nnan 0 0\n1 1 0\n0 1 inf\n3 0 2 3\n3 0 1 2\n3 0 2 9\n"),
    // no faces
    ("ply\nformat ascii 1.0\nelement vertex 1\nproperty char x\nproperty uchar y\n"
     "property int8 z\nend_header\n1 2 3\n"),
};

const char* const kObj[] = {
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0.5\nf 1 2 3\nf 1 3 4\n",
    ("# header comment\n# second\nmtllib a.mtl\nmtllib b.mtl\nv 0 0 0 1 0.5 0\nv 1 0 0\n"
     "v 0 1 0 1\nv 0 0 1 0.2 0.3 0.4\nvt 0 0\nvt 1 0 0\nvt 0 1\nvn 0 0 1\nvn 1 0 0\n"
     "usemtl red\nf 1/1/1 2/2/1 3/3/1\nusemtl blue\nf 1//2 3//2 4//2\nusemtl red\n"
     "f -4/-3 -2/-1 -1/-2\ng group\no object\ns 1\nl 1 2\np 3\n"),
    ("v 0 \\\n 0 0\nv 1 0 0 # x\nv 0 1 0\t# y\nvn 0 0 1 # up\nf 1//1 2//1 3//1 # face\n"
     "f 1 2\nf 1 2 3 4 5\nv +1.5 -2.5e3 .25\nv 1E-300 -0 123456789.123456789\nf 4 5 1\n"),
    "v 0 0 0\nv nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 3 4\nf 1 2 3\nf 1 3 9\nf 0 1 2\n",
    "v 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nvt 0.5 0.5 0\r\nf 1/1 2/1 3/1\r\n",
};

const char* const kStl[] = {
    ("solid square\n"
     "facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 1 1 0\nendloop\n"
     "endfacet\n"
     "facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 1 0\nvertex 0 1 0\nendloop\n"
     "endfacet\nendsolid square\n"),
    ("solid\n  facet normal 0 0 -1\n    outer loop\n      vertex 0 0 0\n      vertex 0 1 0\n"
     "      vertex 1 0 0\n      vertex 1 1 0\n    endloop\n  endfacet\n"
     "  facet normal 0 0 1\n    outer loop\n      vertex 1e2 -0 +3.5\n      vertex nan 0 0\n"
     "      vertex 1 1 1\n    endloop\n  endfacet\n"),
};

const char* const kManifest[] = {
    "{}",
    "{\"format_version\": 1, \"generation\": 0}",
    ("{\"comments\": [\"c\"], \"obj_info\": [], \"mtllibs\": [\"a.mtl\"], \"materials\": "
     "[\"red\"], "
     "\"stl_header\": \"solid x\", \"source_format\": \"obj\", \"face_count_type\": \"uchar\", "
     "\"face_index_type\": \"int\", \"vertex_attributes\": [{\"name\": \"color\", "
     "\"components\": 3, \"file_type\": \"float\", \"file_names\": [\"r\", \"g\", \"b\"], "
     "\"normalize\": \"nan\"}], \"face_attributes\": [], \"corner_attributes\": []}"),
};

// ------------------------------------------------------------------ binary seeds

/// Read `in` with `read` and write it with `writer` (the project's own binary encodings).
template <class Reader>
void recode(Reader read, const fs::path& in, MeshSink&& writer) {
  read(in.string(), writer, ReadOptions{});
}

/// A chunk with a property of every type on every element kind, seams and metadata.
Chunk rich_chunk() {
  Chunk c(3);
  HalfedgeMesh& m = c.mesh;
  Vertex v[5];
  for (int i = 0; i < 5; ++i) v[i] = m.add_vertex(Vec3(i % 2, i / 2, 0.1 * i));
  m.add_triangle(v[0], v[1], v[2]);
  m.add_triangle(v[2], v[1], v[3]);
  m.add_triangle(v[2], v[3], v[4]);
  c.global_ids = {100, 101, 102, local_global_id(3, 3), 104};
  auto vi = m.add_vertex_property<int32_t>("label", 7);
  auto vf = m.add_vertex_property<float>("quality", 0.5f);
  auto v4 = m.add_vertex_property<Vec4>("color", Vec4(1, 1, 1, 1));
  for (size_t i = 0; i < m.vertices_size(); ++i) {
    vi[i] = static_cast<int32_t>(i) - 2;
    vf[i] = 0.25f * static_cast<float>(i);
    v4[i] = Vec4(i / 4.0, 0.5, 0.25, 1);
  }
  auto hp = m.add_halfedge_property<Vec2>("texcoord", Vec2(-1, -1));
  for (size_t i = 0; i < m.halfedges_size(); ++i) hp[i] = Vec2(i * 0.125, 1);
  auto ed = m.add_edge_property<double>("crease", 0.0);
  for (size_t i = 0; i < m.edges_size(); ++i) ed[i] = 1.0 / (i + 1);
  auto fv = m.add_face_property<Vec3>("fnormal", Vec3(0, 0, 1));
  for (size_t i = 0; i < m.faces_size(); ++i) fv[i] = Vec3(0, 0, i);
  m.metadata().comments = {"rich chunk"};
  m.metadata().source_format = "ply-binary-le";
  SeamTable& s = c.seams;
  s.vertex_local = {0, 4};
  s.vertex_global = {100, 104};
  s.vertex_owner = {1, 3};
  s.copy_offsets = {0, 1, 3};
  s.copy_chunks = {1, 1, 2};
  for (Halfedge h : m.halfedges())
    if (m.is_boundary(h) && s.border_halfedge.size() < 2) s.border_halfedge.push_back(h.idx());
  s.twin_chunk.assign(s.border_halfedge.size(), 1);
  s.twin_halfedge.assign(s.border_halfedge.size(), 5);
  return c;
}

/// Bitsets of every chunk state, and edge cases (no chunk, empty chunks, a full last word).
std::vector<ChunkedBitset> bitsets() {
  std::vector<ChunkedBitset> out;
  out.emplace_back();
  ChunkedBitset a({0, 1, 64, 65, 130, 7});
  a.set(1, 0);
  a.set(2, 0);
  a.set(2, 63);
  a.set_range(3, 0, 65, true);
  a.set_range(4, 10, 120, true);
  out.push_back(a);
  ChunkedBitset b({128});
  b.set(0, 127);
  out.push_back(b);
  ChunkedBitset c({3, 3});
  c.fill(true);
  c.set(1, 1, false);
  out.push_back(c);
  return out;
}

/// The first `max_faces` faces of an OBJ as a file of their own: the header comments and
/// mtllib lines, the vertices, texture coordinates and normals those faces use (renumbered in
/// order of first use), the faces. Faces with relative (negative) indices are left out.
std::string obj_head(const std::string& text, size_t max_faces) {
  std::istringstream in(text);
  std::string line, head;
  std::vector<std::string> tables[3];  // v, vt, vn lines
  std::vector<std::string> faces;
  bool header = true;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string kw;
    ls >> kw;
    if (header && (kw.empty() || kw[0] == '#' || kw == "mtllib")) {
      head += line + "\n";
      continue;
    }
    header = false;
    if (kw == "v") tables[0].push_back(line);
    if (kw == "vt") tables[1].push_back(line);
    if (kw == "vn") tables[2].push_back(line);
    if (kw == "f" && faces.size() < max_faces) faces.push_back(line);
  }
  std::vector<std::vector<long long>> renumber(3);
  for (int t = 0; t < 3; ++t) renumber[t].assign(tables[t].size() + 1, 0);
  std::string used[3], out_faces;
  long long next[3] = {1, 1, 1};
  for (const std::string& f : faces) {
    std::istringstream ls(f);
    std::string kw, corner, rewritten = "f";
    ls >> kw;
    bool ok = true;
    while (ok && ls >> corner) {
      rewritten += ' ';
      size_t part = 0, start = 0;
      for (size_t i = 0; i <= corner.size() && ok; ++i) {
        if (i < corner.size() && corner[i] != '/') continue;
        const std::string num = corner.substr(start, i - start);
        if (part > 0) rewritten += '/';
        if (!num.empty()) {
          const long long k = part < 3 ? std::atoll(num.c_str()) : 0;
          if (k <= 0 || k > static_cast<long long>(tables[part].size())) {
            ok = false;
            break;
          }
          if (renumber[part][k] == 0) {
            renumber[part][k] = next[part]++;
            used[part] += tables[part][k - 1] + "\n";
          }
          rewritten += std::to_string(renumber[part][k]);
        }
        ++part;
        start = i + 1;
      }
    }
    if (ok) out_faces += rewritten + "\n";
  }
  return head + used[0] + used[1] + used[2] + out_faces;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s OUT [DATA]\n", argv[0]);
    return 2;
  }
  try {
    const fs::path out = argv[1];
    for (const char* d : {"ply", "obj", "stl", "chunk", "manifest", "selection"}) {
      fs::remove_all(out / d);
      fs::create_directories(out / d);
    }
    const fs::path work = out / "work";
    fs::remove_all(work);
    fs::create_directories(work);

    // PLY: the texts, and each in both binary encodings.
    int n = 0;
    for (const char* text : kPly) {
      const fs::path p = out / "ply" / ("ascii" + std::to_string(n) + ".ply");
      write_file(p, text);
      PlyWriteOptions le, be;
      le.format = PlyFormat::BinaryLittleEndian;
      be.format = PlyFormat::BinaryBigEndian;
      try {
        recode(read_ply, p,
               PlyWriter((out / "ply" / ("le" + std::to_string(n) + ".ply")).string(), le));
        recode(read_ply, p,
               PlyWriter((out / "ply" / ("be" + std::to_string(n) + ".ply")).string(), be));
      } catch (const Error&) {
        // (the seeds made to fail: kept as text only)
      }
      ++n;
    }
    // OBJ: the texts, and the heads of the data set's OBJ files.
    n = 0;
    for (const char* text : kObj)
      write_file(out / "obj" / ("t" + std::to_string(n++) + ".obj"), text);
    if (argc > 2 && fs::is_directory(argv[2])) {
      for (const auto& e : fs::directory_iterator(argv[2])) {
        if (e.path().extension() != ".obj") continue;
        write_file(out / "obj" / ("head_" + e.path().filename().string()),
                   obj_head(read_file(e.path()), 48));
      }
    }
    // STL: the texts, and each in binary.
    n = 0;
    for (const char* text : kStl) {
      const fs::path p = out / "stl" / ("ascii" + std::to_string(n) + ".stl");
      write_file(p, text);
      try {
        recode(read_stl, p,
               StlWriter((out / "stl" / ("bin" + std::to_string(n) + ".stl")).string()));
      } catch (const Error&) {
      }
      ++n;
    }

    // Stores: a grid of 11 x 11 quads in chunks of about 64 faces (seams between them), and
    // the PLY seed with every kind of attribute.
    ImportOptions io;
    io.chunk_faces = 64;
    io.memory_budget = uint64_t(64) << 20;
    io.tmp_dir = (work / "tmp").string();
    fs::create_directories(io.tmp_dir);
    const fs::path grid = work / "grid.obj";
    const int side = 12;
    std::string text;
    for (int y = 0; y < side; ++y)
      for (int x = 0; x < side; ++x)
        text += "v " + std::to_string(x) + " " + std::to_string(y) + " " +
                std::to_string(x * y % 5) + "\n";
    for (int y = 0; y + 1 < side; ++y)
      for (int x = 0; x + 1 < side; ++x) {
        const int a = 1 + x + side * y;
        text += "f " + std::to_string(a) + " " + std::to_string(a + 1) + " " +
                std::to_string(a + side + 1) + " " + std::to_string(a + side) + "\n";
      }
    write_file(grid, text);
    import_mesh(grid.string(), (work / "grid.mps").string(), io);
    import_mesh((out / "ply" / "ascii1.ply").string(), (work / "rich.mps").string(), io);
    for (const char* store : {"grid.mps", "rich.mps"}) {
      const fs::path dir = work / store;
      write_file(out / "manifest" / (std::string(store) + ".json"),
                 read_file(dir / "manifest.json"));
      for (const auto& e : fs::directory_iterator(dir / "chunks"))
        write_file(out / "chunk" / (std::string(store) + "_" + e.path().filename().string()),
                   read_file(e.path()));
    }
    n = 0;
    for (const char* text : kManifest)
      write_file(out / "manifest" / ("t" + std::to_string(n++) + ".json"), text);
    write_file(out / "chunk" / "rich.bin", encode_chunk(rich_chunk()));
    write_file(out / "chunk" / "empty.bin", encode_chunk(Chunk(0)));

    // Selections: bare bitsets and selection files ("MPSL", kind, bitset).
    n = 0;
    for (const ChunkedBitset& b : bitsets()) {
      const std::vector<uint8_t> bytes = b.serialize();
      write_file(out / "selection" / ("bits" + std::to_string(n) + ".bin"), bytes);
      std::vector<uint8_t> file = {'M', 'P', 'S', 'L', static_cast<uint8_t>(n % 4)};
      file.insert(file.end(), bytes.begin(), bytes.end());
      write_file(out / "selection" / ("file" + std::to_string(n) + ".mpsl"), file);
      ++n;
    }
    fs::remove_all(work);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fuzz_seeds: %s\n", e.what());
    return 1;
  }
  return 0;
}
