// Stores shared by processes and stores on a full disk: one writer at a time, readers keep the
// generation they opened, a writer never replaces a generation it did not see, and a write
// that runs out of space fails with a clear error, leaving the previous generation readable
// and no temporaries behind. Each case runs the other party in a forked child.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "ooc/chunked_mesh.h"
#include "ooc/import/importer.h"
#include "ooc/io/mesh_io.h"
#include "ooc/store/store.h"
#include "ops/delete_elements.h"
#include "ops/select.h"

using namespace meshpipe;
namespace fs = std::filesystem;

namespace {

std::string tmp(const std::string& name) {
  return (fs::temp_directory_path() / ("mp_safety_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

/// A store of an n x n grid (2n^2 triangles) in chunks of `chunk_faces` faces.
std::string grid_store(const std::string& name, int n, uint32_t chunk_faces) {
  HalfedgeMesh m;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) m.add_vertex(Vec3(i, j, 0.1 * ((i * 7 + j * 3) % 5)));
  auto v = [&](int i, int j) { return Vertex(0, uint32_t(j * (n + 1) + i)); };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      m.add_triangle(v(i, j), v(i + 1, j), v(i + 1, j + 1));
      m.add_triangle(v(i, j), v(i + 1, j + 1), v(i, j + 1));
    }
  const std::string ply = tmp(name + ".ply"), store = tmp(name + ".mps");
  fs::remove_all(store);
  save_mesh(m, ply);
  ImportOptions o;
  o.chunk_faces = chunk_faces;
  o.memory_budget = 64 << 20;
  import_mesh(ply, store, o);
  fs::remove(ply);
  return store;
}

/// Runs `fn` in a forked child; returns its exit code (128 + signal if it was killed).
template <class Fn>
int in_child(Fn&& fn) {
  const pid_t pid = fork();
  if (pid == 0) {
    int code = 0;
    try {
      code = fn();
    } catch (const std::exception& e) {
      std::fprintf(stderr, "child: %s\n", e.what());
      code = 90;
    }
    _exit(code);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

/// Deletes the faces of the first chunk that has any (a change that writes a chunk).
void delete_some(ChunkedMesh& m) {
  Selection s = empty_selection(*m.seam_index(), ElementKind::Face);
  s.bits().set_all(0, true);
  delete_selected(m, s);
}

std::vector<std::string> temporaries(const std::string& store) {
  std::vector<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(store))
    if (e.path().extension() == ".tmp") out.push_back(e.path().string());
  return out;
}

}  // namespace

TEST(StoreSafety, OneWriterAtATime) {
  const std::string store = grid_store("writers", 40, 800);
  int to_child[2], to_parent[2];
  ASSERT_EQ(pipe(to_child), 0);
  ASSERT_EQ(pipe(to_parent), 0);
  const pid_t pid = fork();
  if (pid == 0) {
    // The first writer: changes a chunk (taking the lock), tells the parent, waits for it.
    int code = 0;
    try {
      Store s = Store::open(store);
      s.write_chunk(s.read_chunk(0));
      char c = 'w';
      if (write(to_parent[1], &c, 1) != 1) code = 91;
      if (read(to_child[0], &c, 1) != 1) code = 92;
      s.commit();
    } catch (const std::exception& e) {
      std::fprintf(stderr, "child: %s\n", e.what());
      code = 90;
    }
    _exit(code);
  }
  char c;
  ASSERT_EQ(read(to_parent[0], &c, 1), 1);
  {
    ChunkedMesh m = ChunkedMesh::open(store, 1 << 20);
    EXPECT_GT(m.n_faces(), 0u);  // reading is fine meanwhile
    delete_some(m);              // (in the cache: nothing is written yet)
    try {
      m.commit();
      ADD_FAILURE() << "a second writer committed";
    } catch (const IoError& e) {
      EXPECT_NE(std::string(e.what()).find("being written by process " + std::to_string(pid)),
                std::string::npos)
          << e.what();
    }
  }
  ASSERT_EQ(write(to_child[1], "g", 1), 1);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  EXPECT_EQ(Store::open(store).manifest().generation, 2u);  // the child's commit
  // Once the writer is done, the next one (opened after it) writes.
  {
    ChunkedMesh m = ChunkedMesh::open(store, 1 << 20);
    const uint64_t before = m.n_faces();
    delete_some(m);
    m.commit();
    EXPECT_LT(ChunkedMesh::open(store).n_faces(), before);
  }
  EXPECT_TRUE(verify_store(store).ok());
  fs::remove_all(store);
}

TEST(StoreSafety, AWriterThatMissedACommitIsRefused) {
  const std::string store = grid_store("stale", 40, 800);
  ChunkedMesh mine = ChunkedMesh::open(store, 1 << 20);  // generation 1
  ASSERT_EQ(in_child([&] {
              ChunkedMesh other = ChunkedMesh::open(store, 1 << 20);
              delete_some(other);
              other.commit();  // generation 2
              return 0;
            }),
            0);
  delete_some(mine);
  try {
    mine.commit();
    ADD_FAILURE() << "a commit built on generation 1 replaced generation 2";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("changed by another process"), std::string::npos)
        << e.what();
  }
  EXPECT_EQ(Store::open(store).manifest().generation, 2u);
  EXPECT_TRUE(verify_store(store).ok());
  fs::remove_all(store);
}

TEST(StoreSafety, AReaderKeepsItsGenerationWhileAWriterCommits) {
  const std::string store = grid_store("reader", 60, 1000);
  Store reader = Store::open(store);
  const Manifest before = reader.manifest();
  std::vector<Chunk> first;
  for (uint32_t c = 0; c < before.chunks.size(); ++c) first.push_back(reader.read_chunk(c));
  // A writer commits several generations, each collecting garbage when it can.
  ASSERT_EQ(in_child([&] {
              for (int k = 0; k < 3; ++k) {
                ChunkedMesh w = ChunkedMesh::open(store, 1 << 20);
                delete_some(w);
                w.commit();
              }
              return 0;
            }),
            0);
  EXPECT_EQ(Store::open(store).manifest().generation, before.generation + 3);
  // Every file of the reader's generation is still there, with the same contents.
  for (uint32_t c = 0; c < before.chunks.size(); ++c) {
    Chunk again = reader.read_chunk(c);
    EXPECT_EQ(again.mesh.positions(), first[c].mesh.positions()) << c;
    EXPECT_EQ(again.global_ids, first[c].global_ids) << c;
  }
  // Once the reader is gone, the next commit collects the old generations' files.
  const size_t files_before = std::distance(fs::directory_iterator(store + "/chunks"), {});
  { Store gone = std::move(reader); }
  {
    ChunkedMesh w = ChunkedMesh::open(store, 1 << 20);
    delete_some(w);
    w.commit();
  }
  const size_t files_after = std::distance(fs::directory_iterator(store + "/chunks"), {});
  EXPECT_LT(files_after, files_before);
  EXPECT_EQ(files_after, Store::open(store).manifest().chunks.size());
  EXPECT_TRUE(verify_store(store).ok());
  fs::remove_all(store);
}

TEST(StoreSafety, AFullDiskFailsTheCommitAndKeepsThePreviousGeneration) {
  const std::string store = grid_store("full", 60, 1000);
  const Manifest before = Store::open(store).manifest();
  const int code = in_child([&] {
    signal(SIGXFSZ, SIG_IGN);  // writes past the limit fail with EFBIG instead
    ChunkedMesh m = ChunkedMesh::open(store, 64 << 20);
    delete_some(m);
    const rlimit small{512, 512};  // bytes per file: no chunk file fits
    setrlimit(RLIMIT_FSIZE, &small);
    try {
      m.commit();
    } catch (const IoError& e) {
      const std::string what = e.what();
      return what.find("File too large") != std::string::npos ? 7 : 8;
    }
    return 0;
  });
  EXPECT_EQ(code, 7) << "the commit did not fail with the operating system's error";
  const Manifest after = Store::open(store).manifest();
  EXPECT_EQ(after.generation, before.generation);
  EXPECT_EQ(after.faces, before.faces);
  EXPECT_TRUE(temporaries(store).empty()) << temporaries(store).front();
  EXPECT_TRUE(verify_store(store).ok());
  fs::remove_all(store);
}

TEST(StoreSafety, AFullDiskFailsTheImportAndLeavesNothing) {
  HalfedgeMesh m;
  for (int j = 0; j <= 80; ++j)
    for (int i = 0; i <= 80; ++i) m.add_vertex(Vec3(i, j, 0));
  for (int j = 0; j < 80; ++j)
    for (int i = 0; i < 80; ++i) {
      const uint32_t a = j * 81 + i;
      m.add_triangle(Vertex(0, a), Vertex(0, a + 1), Vertex(0, a + 82));
      m.add_triangle(Vertex(0, a), Vertex(0, a + 82), Vertex(0, a + 81));
    }
  const std::string ply = tmp("full_import.ply"), store = tmp("full_import.mps");
  save_mesh(m, ply);
  for (uint64_t limit : {uint64_t(4096), uint64_t(64 << 10)}) {
    const int code = in_child([&] {
      signal(SIGXFSZ, SIG_IGN);
      const rlimit small{limit, limit};
      setrlimit(RLIMIT_FSIZE, &small);
      ImportOptions o;
      o.chunk_faces = 2000;
      try {
        import_mesh(ply, store, o);
      } catch (const IoError& e) {
        return std::string(e.what()).find("File too large") != std::string::npos ? 7 : 8;
      }
      return 0;
    });
    EXPECT_EQ(code, 7) << limit;
    EXPECT_FALSE(fs::exists(store)) << limit;
    for (const auto& e : fs::directory_iterator(fs::path(store).parent_path()))
      if (e.path() != fs::path(ply)) {
        EXPECT_EQ(e.path().filename().string().rfind(fs::path(store).stem().string() + ".", 0),
                  std::string::npos)
            << "left behind: " << e.path();
      }
  }
  fs::remove(ply);
}

TEST(StoreSafety, AManifestCountEditedByHandIsCaught) {
  const std::string store = grid_store("edited", 30, 600);
  const std::string path = store + "/manifest.json";
  std::string text;
  {
    std::ifstream in(path);
    text.assign(std::istreambuf_iterator<char>(in), {});
  }
  nlohmann::json j = nlohmann::json::parse(text);
  const uint64_t real = j["vertices"].get<uint64_t>();
  ASSERT_NE(real, 99u);
  j["vertices"] = 99;
  {
    std::ofstream out(path);
    out << j.dump(1);
  }
  const VerifyReport r = verify_store(store);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.problems.front().find("vertices is 99, its chunks have " + std::to_string(real)),
            std::string::npos)
      << r.problems.front();
  try {
    ChunkedMesh::open(store);
    ADD_FAILURE() << "a store whose counts contradict its chunks opened";
  } catch (const FormatError& e) {
    EXPECT_EQ(e.file(), path);
    EXPECT_NE(std::string(e.what()).find("'vertices' is 99"), std::string::npos) << e.what();
  }
  fs::remove_all(store);
}
