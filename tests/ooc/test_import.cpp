// Out-of-core import: counts and traversal across seams equal to the in-core mesh of the same
// file, import -> export round trips, verify, memory budget (import and export), the same store
// whatever the thread count and budget, cancellation and bad input.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <tbb/global_control.h>
#include <unistd.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif

#include <algorithm>
#include <array>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <set>

#include "core/memory.h"
#include "ooc/chunked_mesh.h"
#include "ooc/export.h"
#include "ooc/import/importer.h"
#include "ooc/io/mesh_io.h"
#include "ooc/io/ply_io.h"
#include "ooc/store/store.h"
#include "ops/mesh_info.h"
#include "tools/synth.h"

namespace fs = std::filesystem;
using namespace meshpipe;

namespace {

std::string tmp(const std::string& name) {
  return (fs::temp_directory_path() / ("mp_imp_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

std::string synth_file(uint64_t faces, bool closed, uint64_t seed, const std::string& name) {
  std::string p = tmp(name);
  if (!fs::exists(p)) {
    SynthOptions o;
    o.faces = faces;
    o.closed = closed;
    o.seed = seed;
    PlyWriter w(p);
    synthesize_scan(w, o);
  }
  return p;
}

/// Runs `fn` in a child process and returns how much its peak RSS grew over its RSS before
/// `fn`, or ~0 if `fn` threw. In a child, the figure leaves out the test process's own history;
/// freed memory the child inherits is handed back first so that `fn` cannot reuse it unseen.
uint64_t peak_rss_growth_in_child(const std::function<void()>& fn) {
  int pipefd[2];
  if (::pipe(pipefd) != 0) return ~uint64_t(0);
  pid_t pid = ::fork();
  if (pid < 0) return ~uint64_t(0);
  if (pid == 0) {
    ::close(pipefd[0]);
    uint64_t growth = ~uint64_t(0);
    try {
#ifdef __GLIBC__
      malloc_trim(0);
#endif
      reset_peak_rss();
      const uint64_t before = current_rss_bytes();
      fn();
      growth = peak_rss_bytes() - before;
    } catch (...) {
    }
    ssize_t w = ::write(pipefd[1], &growth, sizeof growth);
    (void)w;
    ::_exit(0);
  }
  ::close(pipefd[1]);
  uint64_t growth = ~uint64_t(0);
  if (::read(pipefd[0], &growth, sizeof growth) != ssize_t(sizeof growth)) growth = ~uint64_t(0);
  ::close(pipefd[0]);
  int status = 0;
  ::waitpid(pid, &status, 0);
  return growth;
}

std::string bunny() {
  return std::string(MESHPIPE_SHARED_DATA) + "/bunny.obj";
}

std::string import_fresh(const std::string& in, const std::string& name, uint32_t chunk_faces,
                         uint64_t budget = 64 << 20) {
  std::string store = tmp(name);
  fs::remove_all(store);
  ImportOptions o;
  o.chunk_faces = chunk_faces;
  o.memory_budget = budget;
  import_mesh(in, store, o);
  return store;
}

/// Compares the chunked mesh with the in-core mesh of the same file: counts, then for every
/// `stride`-th vertex its neighbours, faces and boundary flag, and for every face halfedge of
/// those faces the opposite across seams.
void expect_same_topology(const std::string& file, const ChunkedMesh& cm, int stride) {
  LoadResult in = load_mesh(file);
  const HalfedgeMesh& m = in.mesh;
  EXPECT_EQ(cm.n_vertices(), m.n_vertices());
  EXPECT_EQ(cm.n_faces(), m.n_faces());
  EXPECT_EQ(cm.n_edges(), m.n_edges());
  size_t boundary = 0;
  for (Edge e : m.edges()) boundary += m.is_boundary(e);
  EXPECT_EQ(cm.n_boundary_edges(), boundary);

  int64_t count = 0, checked = 0;
  cm.for_each_vertex([&](Vertex v) {
    if (count++ % stride) return;
    ++checked;
    const uint64_t g = cm.global_id(v);
    ASSERT_LT(g, m.vertices_size());
    Vertex iv = m.vertex_handle(static_cast<uint32_t>(g));
    EXPECT_EQ(cm.position(v), m.position(iv));
    std::set<uint64_t> a, b;
    for (Vertex w : cm.vertices(v)) a.insert(cm.global_id(w));
    for (Vertex w : m.vertices(iv)) b.insert(w.idx());
    ASSERT_EQ(a, b) << "one-ring of vertex " << g;
    EXPECT_EQ(cm.faces(v).size(), m.faces(iv).size()) << "faces of vertex " << g;
    EXPECT_EQ(cm.is_boundary(v), m.is_boundary(iv)) << "boundary flag of vertex " << g;
    for (Face f : cm.faces(v)) {
      Halfedge h = cm.halfedge(f);
      const Halfedge h0 = h;
      do {
        Halfedge o = cm.opposite_halfedge(h);
        EXPECT_EQ(cm.global_id(cm.from_vertex(o)), cm.global_id(cm.to_vertex(h)));
        EXPECT_EQ(cm.global_id(cm.to_vertex(o)), cm.global_id(cm.from_vertex(h)));
        Halfedge ih =
            m.find_halfedge(m.vertex_handle(static_cast<uint32_t>(cm.global_id(cm.from_vertex(h)))),
                            m.vertex_handle(static_cast<uint32_t>(cm.global_id(cm.to_vertex(h)))));
        ASSERT_TRUE(ih.is_valid());
        EXPECT_EQ(cm.is_boundary(o), m.is_boundary(m.opposite_halfedge(ih)));
        if (!cm.is_boundary(o)) {
          EXPECT_EQ(cm.opposite_halfedge(o), h);
        }
        h = cm.next_halfedge(h);
      } while (h != h0);
    }
  });
  EXPECT_GT(checked, 10);
}

/// Faces as sorted lists of vertex positions (rotation-normalized), for comparing meshes up to
/// vertex renumbering.
std::vector<std::vector<std::array<double, 3>>> face_set(const HalfedgeMesh& m) {
  std::vector<std::vector<std::array<double, 3>>> out;
  for (Face f : m.faces()) {
    std::vector<std::array<double, 3>> p;
    for (Vertex v : m.vertices(f)) {
      const Vec3& x = m.position(v);
      p.push_back({x[0], x[1], x[2]});
    }
    std::rotate(p.begin(), std::min_element(p.begin(), p.end()), p.end());
    out.push_back(p);
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

TEST(Import, BunnyCountsAndSeamTraversalEqualInCore) {
  if (!fs::exists(bunny())) GTEST_SKIP();
  std::string store = import_fresh(bunny(), "bunny.mps", 4096);
  ChunkedMesh cm = ChunkedMesh::open(store, 8 << 20);
  EXPECT_GT(cm.n_chunks(), 10u);
  EXPECT_EQ(cm.n_vertices(), 35947u);
  EXPECT_EQ(cm.n_faces(), 69451u);
  EXPECT_EQ(cm.n_edges(), 104288u);
  EXPECT_EQ(cm.n_boundary_edges(), 223u);
  expect_same_topology(bunny(), cm, 7);
  MeshInfo info = store_info(store, 8 << 20);
  EXPECT_EQ(info.referenced_vertices, 34834u);
  EXPECT_EQ(info.boundary_loops, 5u);
  EXPECT_GT(info.seam_vertices, 0u);
  EXPECT_TRUE(verify_store(store).ok());
}

TEST(Import, SyntheticManyChunksUnderEvictingBudget) {
  const std::string in = synth_file(100000, true, 5, "synth100k.ply");
  std::string store = import_fresh(in, "synth.mps", 1000, 16 << 20);
  ChunkedMesh cm = ChunkedMesh::open(store, 3 << 20);  // a few chunks at a time
  EXPECT_GT(cm.n_chunks(), 60u);
  expect_same_topology(in, cm, 97);
  CacheStats s = cm.cache()->stats();
  EXPECT_GT(s.evictions, 0u);
  EXPECT_LE(s.peak_resident_bytes, s.budget_bytes);
  VerifyReport v = verify_store(store);
  EXPECT_TRUE(v.ok()) << (v.problems.empty() ? "" : v.problems.front());
}

TEST(Import, ExportRoundTripsEveryFormat) {
  const std::string in = synth_file(20000, false, 9, "synth20k_open.ply");
  std::string store = import_fresh(in, "rt.mps", 700);
  LoadResult orig = load_mesh(in);
  for (const char* ext : {"ply", "obj", "stl"}) {
    const std::string out = tmp(std::string("rt_out.") + ext);
    ExportOptions eo;
    eo.memory_budget = 4 << 20;
    ExportReport r = export_store(store, out, eo);
    LoadResult back = load_mesh(out);
    EXPECT_EQ(r.faces, orig.mesh.n_faces()) << ext;
    EXPECT_EQ(face_set(back.mesh), face_set(orig.mesh)) << ext;
    if (std::string(ext) != "stl") {  // STL drops unreferenced vertices
      EXPECT_EQ(back.mesh.n_vertices(), orig.mesh.n_vertices()) << ext;
      auto a = back.mesh.positions(), b = orig.mesh.positions();
      auto key = [](const Vec3& x) { return std::array<double, 3>{x[0], x[1], x[2]}; };
      std::vector<std::array<double, 3>> ka, kb;
      for (auto& x : a) ka.push_back(key(x));
      for (auto& x : b) kb.push_back(key(x));
      std::sort(ka.begin(), ka.end());
      std::sort(kb.begin(), kb.end());
      EXPECT_EQ(ka, kb) << ext;
    }
  }
}

TEST(Import, ObjAttributesAreCarried) {
  // Vertex colors and per-corner texture coordinates survive import -> export.
  std::string obj;
  const int n = 30;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i)
      obj += "v " + std::to_string(i) + " " + std::to_string(j) + " 0 " +
             std::to_string(i / double(n)) + " 0.5 " + std::to_string(j / double(n)) + "\n";
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i)
      obj += "vt " + std::to_string(i / double(n)) + " " + std::to_string(j / double(n)) + "\n";
  auto id = [&](int i, int j) { return std::to_string(j * (n + 1) + i + 1); };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i)
      obj += "f " + id(i, j) + "/" + id(i, j) + " " + id(i + 1, j) + "/" + id(i + 1, j) + " " +
             id(i + 1, j + 1) + "/" + id(i + 1, j + 1) + " " + id(i, j + 1) + "/" + id(i, j + 1) +
             "\n";
  const std::string in = tmp("attr.obj");
  std::ofstream(in) << obj;
  std::string store = import_fresh(in, "attr.mps", 100);
  const std::string out = tmp("attr_out.obj");
  export_store(store, out);
  LoadResult a = load_mesh(in), b = load_mesh(out);
  EXPECT_EQ(face_set(a.mesh), face_set(b.mesh));
  auto ca = a.mesh.get_vertex_property<Vec3>("color");
  auto cb = b.mesh.get_vertex_property<Vec3>("color");
  auto ta = a.mesh.get_halfedge_property<Vec2>("texcoord");
  auto tb = b.mesh.get_halfedge_property<Vec2>("texcoord");
  ASSERT_TRUE(ca && cb && ta && tb);
  // Per position: the same color; per corner (face position list + corner): the same uv.
  std::map<std::array<double, 3>, Vec3> colors;
  for (Vertex v : a.mesh.vertices()) {
    const Vec3& p = a.mesh.position(v);
    colors[{p[0], p[1], p[2]}] = ca[v];
  }
  for (Vertex v : b.mesh.vertices()) {
    const Vec3& p = b.mesh.position(v);
    EXPECT_EQ(cb[v], (colors[{p[0], p[1], p[2]}]));
  }
  std::map<std::array<double, 6>, Vec2> uv;
  auto corner_key = [](const HalfedgeMesh& m, Halfedge h) {
    const Vec3 &p = m.position(m.to_vertex(h)), &q = m.position(m.from_vertex(h));
    return std::array<double, 6>{p[0], p[1], p[2], q[0], q[1], q[2]};
  };
  for (Halfedge h : a.mesh.halfedges())
    if (!a.mesh.is_boundary(h)) uv[corner_key(a.mesh, h)] = ta[h];
  for (Halfedge h : b.mesh.halfedges()) {
    if (!b.mesh.is_boundary(h)) {
      EXPECT_EQ(tb[h], uv[corner_key(b.mesh, h)]);
    }
  }
}

TEST(Import, PeakMemoryFollowsTheBudget) {
  // A mesh whose in-core halfedge form is several times the budget, imported and exported in
  // child processes whose peak RSS growth is measured.
#if defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "under AddressSanitizer RSS holds its shadow memory and freed-block quarantine";
#endif
#if defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "under ThreadSanitizer RSS holds its shadow memory and its history";
#endif
  const std::string in = synth_file(2000000, true, 3, "synth2M.ply");
  const std::string store = tmp("budget.mps");
  const std::string out = tmp("budget_out.ply");
  fs::remove_all(store);
  const uint64_t budget = 24ull << 20;
  // What the budget does not cover: the runtime (TBB threads' stacks, stdio buffers of the
  // temporary files and the reader, the writer's buffer).
  const uint64_t slack = 16ull << 20;
  const uint64_t import_growth = peak_rss_growth_in_child([&] {
    ImportOptions o;
    o.memory_budget = budget;
    o.chunk_faces = 16384;
    import_mesh(in, store, o);
  });
  ASSERT_NE(import_growth, ~uint64_t(0)) << "import failed in the child";
  const uint64_t export_growth = peak_rss_growth_in_child([&] {
    ExportOptions o;
    o.memory_budget = budget;
    export_store(store, out, o);
  });
  ASSERT_NE(export_growth, ~uint64_t(0)) << "export failed in the child";
  RecordProperty("import_peak_rss_growth", std::to_string(import_growth));
  RecordProperty("export_peak_rss_growth", std::to_string(export_growth));
  EXPECT_LT(import_growth, budget + slack) << "import peak RSS growth " << import_growth;
  EXPECT_LT(export_growth, budget + slack) << "export peak RSS growth " << export_growth;
  // Loaded after the children ran, so that none of them could reuse this memory.
  LoadResult incore = load_mesh(in);
  EXPECT_GT(incore.mesh.memory_bytes(), 4 * budget);
  ChunkedMesh cm = ChunkedMesh::open(store, budget);
  EXPECT_EQ(cm.n_faces(), incore.mesh.n_faces());
  EXPECT_EQ(cm.n_vertices(), incore.mesh.n_vertices());
  LoadResult back = load_mesh(out);
  EXPECT_EQ(back.mesh.n_faces(), incore.mesh.n_faces());
  EXPECT_EQ(back.mesh.n_vertices(), incore.mesh.n_vertices());
  fs::remove(out);
  fs::remove_all(store);
}

TEST(Import, StoreIsTheSameWhateverThreadsAndBudget) {
  // The chunk files must not depend on scheduling: one thread or several, a budget that keeps
  // every chunk and matches the seams at once, or one that spills chunks and splits the
  // matching into several ranges of global ids.
  const std::string in = synth_file(600000, true, 3, "synth600k.ply");
  auto run = [&](const std::string& name, uint64_t budget, int threads, ImportReport* rep) {
    std::string store = tmp(name);
    fs::remove_all(store);
    std::unique_ptr<tbb::global_control> limit;
    if (threads > 0)
      limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                    threads);
    ImportOptions o;
    o.memory_budget = budget;
    o.chunk_faces = 16384;
    *rep = import_mesh(in, store, o);
    return Store::open(store).manifest();
  };
  ImportReport big, small1, small;
  const Manifest a = run("same_big.mps", 512ull << 20, 0, &big);
  const Manifest b = run("same_small1.mps", 4ull << 20, 1, &small1);
  const Manifest c = run("same_small.mps", 4ull << 20, 0, &small);
  EXPECT_EQ(big.match_ranges, 1u);
  EXPECT_GT(small1.match_ranges, 1u);
  EXPECT_GT(small.match_ranges, 1u);
  ASSERT_GT(a.chunks.size(), 20u);
  ASSERT_EQ(b.chunks.size(), a.chunks.size());
  ASSERT_EQ(c.chunks.size(), a.chunks.size());
  for (size_t i = 0; i < a.chunks.size(); ++i) {
    EXPECT_EQ(b.chunks[i].checksum, a.chunks[i].checksum) << "chunk " << i;
    EXPECT_EQ(c.chunks[i].checksum, a.chunks[i].checksum) << "chunk " << i;
  }
  EXPECT_EQ(b.seam_vertices, a.seam_vertices);
  EXPECT_EQ(c.edges, a.edges);
  EXPECT_EQ(small.unmatched_borders, big.unmatched_borders);
  EXPECT_TRUE(verify_store(tmp("same_small.mps")).ok());
  for (const char* name : {"same_big.mps", "same_small1.mps", "same_small.mps"})
    fs::remove_all(tmp(name));
}

TEST(Import, CancelAndBadInputLeaveNoStore) {
  const std::string in = synth_file(20000, true, 1, "synth20k.ply");
  const std::string store = tmp("cancel.mps");
  fs::remove_all(store);
  ImportOptions o;
  o.chunk_faces = 1000;
  int calls = 0;
  o.progress = [&](double) { return ++calls < 5; };
  EXPECT_THROW(import_mesh(in, store, o), Cancelled);
  EXPECT_FALSE(fs::exists(store));
  EXPECT_FALSE(fs::exists(store + ".import-tmp"));

  const std::string bad = tmp("bad.obj");
  std::ofstream(bad) << "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n";
  EXPECT_THROW(import_mesh(bad, store, {}), FormatError);
  EXPECT_FALSE(fs::exists(store));
  EXPECT_THROW(import_mesh(in, fs::temp_directory_path().string(), {}), InvalidArgument);
}

TEST(Import, ModifyChunksInParallelAndCommit) {
  const std::string in = synth_file(20000, true, 1, "synth20k.ply");
  std::string store = import_fresh(in, "modify.mps", 1500);
  uint64_t generation = 0;
  {
    ChunkedMesh cm = ChunkedMesh::open(store, 2 << 20);  // forces write-back on eviction
    generation = cm.manifest()->generation;
    cm.for_each_chunk_mut([](Chunk& c) {
      for (Vertex v : c.mesh.vertices()) c.mesh.position(v)[2] += 1.0;
    });
    cm.commit();
  }
  ChunkedMesh back = ChunkedMesh::open(store, 2 << 20);
  EXPECT_EQ(back.manifest()->generation, generation + 1);
  LoadResult orig = load_mesh(in);
  back.for_each_vertex([&](Vertex v) {
    const Vec3 p = orig.mesh.position(orig.mesh.vertex_handle(uint32_t(back.global_id(v))));
    EXPECT_EQ(back.position(v), Vec3(p[0], p[1], p[2] + 1.0));
  });
  EXPECT_TRUE(verify_store(store).ok());
}

TEST(Import, PointCloudTrailingVerticesAndDegenerateFaces) {
  // No faces at all: every vertex is kept, as isolated vertices.
  const std::string cloud = tmp("cloud.obj");
  {
    std::ofstream f(cloud);
    for (int i = 0; i < 30000; ++i) f << "v " << i % 173 << " " << i / 173 << " " << i % 7 << "\n";
  }
  std::string store = import_fresh(cloud, "cloud.mps", 1000);
  ChunkedMesh cm = ChunkedMesh::open(store);
  EXPECT_EQ(cm.n_vertices(), 30000u);
  EXPECT_EQ(cm.n_faces(), 0u);
  EXPECT_TRUE(verify_store(store).ok());

  // A grid with faces that repeat an index and 20000 trailing unreferenced vertices.
  const std::string grid = tmp("grid_degenerate.obj");
  {
    std::ofstream f(grid);
    const int n = 40;
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i <= n; ++i) f << "v " << i << " " << j << " 0\n";
    auto id = [&](int i, int j) { return j * (n + 1) + i + 1; };
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        f << "f " << id(i, j) << " " << id(i + 1, j) << " " << id(i + 1, j + 1) << "\n";
        f << "f " << id(i, j) << " " << id(i + 1, j + 1) << " " << id(i, j + 1) << "\n";
        if ((i + j) % 9 == 0)
          f << "f " << id(i, j) << " " << id(i, j) << " " << id(i + 1, j) << "\n";
      }
    for (int k = 0; k < 20000; ++k) f << "v 100 " << k << " 1\n";
  }
  std::string s2 = import_fresh(grid, "grid_degenerate.mps", 300);
  ChunkedMesh g = ChunkedMesh::open(s2, 8 << 20);
  LoadResult in = load_mesh(grid);
  EXPECT_EQ(g.n_vertices(), in.mesh.n_vertices());
  EXPECT_EQ(g.n_faces(), in.mesh.n_faces());
  MeshInfo info = store_info(s2);
  EXPECT_EQ(info.referenced_vertices, in.build.referenced_vertices);
  EXPECT_EQ(info.boundary_loops, 1u);
  expect_same_topology(grid, g, 5);
  EXPECT_TRUE(verify_store(s2).ok());
}

TEST(Import, BoundaryWalkCrossesSeams) {
  // Walking the outer boundary of an open patch cut into many chunks with next_halfedge
  // visits every boundary edge once and comes back, never stopping at a chunk border.
  const std::string in = synth_file(20000, false, 4, "synth20k_open_b.ply");
  std::string store = import_fresh(in, "walk.mps", 500);
  ChunkedMesh cm = ChunkedMesh::open(store, 8 << 20);
  LoadResult ref = load_mesh(in);
  // Find a true boundary halfedge of the chunked mesh, and the length of its loop in core.
  Halfedge start;
  cm.for_each_face([&](Face f) {
    if (start.is_valid()) return;
    Halfedge h = cm.halfedge(f);
    for (int k = 0; k < 3; ++k, h = cm.next_halfedge(h)) {
      Halfedge o = cm.opposite_halfedge(h);
      if (cm.is_boundary(o)) {
        start = o;
        return;
      }
    }
  });
  ASSERT_TRUE(start.is_valid());
  Halfedge ih =
      ref.mesh.find_halfedge(ref.mesh.vertex_handle(uint32_t(cm.global_id(cm.from_vertex(start)))),
                             ref.mesh.vertex_handle(uint32_t(cm.global_id(cm.to_vertex(start)))));
  ASSERT_TRUE(ih.is_valid() && ref.mesh.is_boundary(ih));
  size_t loop = 0;
  Halfedge x = ih;
  do {
    ++loop;
    x = ref.mesh.next_halfedge(x);
  } while (x != ih);
  size_t n = 0;
  Halfedge y = start, iy = ih;
  do {
    ASSERT_TRUE(cm.is_boundary(y));
    EXPECT_EQ(cm.global_id(cm.from_vertex(y)), ref.mesh.from_vertex(iy).idx());
    EXPECT_EQ(cm.prev_halfedge(cm.next_halfedge(y)), y);
    y = cm.next_halfedge(y);
    iy = ref.mesh.next_halfedge(iy);
    ASSERT_LE(++n, loop);
  } while (y != start);
  EXPECT_EQ(n, loop);
}
