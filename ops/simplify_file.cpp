#include "ops/simplify_file.h"

#include <tbb/global_control.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <thread>

#include "core/memory.h"
#include "ooc/chunked_mesh.h"
#include "ooc/export.h"
#include "ooc/import/importer.h"
#include "ooc/io/mesh_io.h"
#include "ooc/io/publish.h"
#include "ooc/store/store.h"

namespace meshpipe {

namespace fs = std::filesystem;

namespace {

/// Working memory of simplifying a mesh in memory, per face (the loaded mesh, the engine, the
/// result), with room to spare.
constexpr uint64_t kInMemoryBytesPerFace = 320;
/// The fewest bytes a face takes in a file whose header gives no count (an OBJ: "f a b c" and
/// half a "v x y z" line), so that the face count is not underestimated.
constexpr uint64_t kFileBytesPerFaceMin = 16;
/// What the process takes besides the cache and the working sets (code, libraries, buffers).
constexpr uint64_t kBaseBytes = uint64_t(16) << 20;

bool is_store_dir(const std::string& p) {
  return fs::is_directory(p) && fs::exists(fs::path(p) / "manifest.json");
}

/// Threads for simplifying a store whose largest chunk has `biggest` faces within `budget`
/// bytes in all: half of it at most for the working sets of the chunks simplified at once.
int simplify_threads(uint64_t biggest, uint64_t budget) {
  const int hw = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  if (biggest == 0) return hw;
  return static_cast<int>(
      std::clamp<uint64_t>(budget / 2 / (biggest * kChunkWorkBytesPerFace), 1, hw));
}

/// Removes `path` (a file or directory) unless disarmed.
struct RemoveOnFailure {
  std::string path;
  ~RemoveOnFailure() {
    if (path.empty()) return;
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

}  // namespace

SimplifyResult simplify_store(const std::string& path, uint64_t budget, const SimplifyOptions& o) {
  if (budget == 0) budget = default_memory_budget();
  uint64_t biggest = 0;
  {
    const ChunkedMesh probe = ChunkedMesh::open(path, budget / 10 * 6);
    if (const Manifest* man = probe.manifest())
      for (const ChunkInfo& c : man->chunks) biggest = std::max(biggest, c.faces);
  }
  const int threads = simplify_threads(biggest, budget);
  const uint64_t work = uint64_t(threads) * biggest * kChunkWorkBytesPerFace + kBaseBytes;
  // At most 60% for the cache: after the first pass the chunks are small and their arrays come
  // from malloc's arenas, where freed blocks stay; a larger cache went over the budget there.
  const uint64_t cache =
      std::clamp<uint64_t>(budget > work ? budget - work : 0, budget / 4, budget / 10 * 6);
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, size_t(threads));
  ChunkedMesh m = ChunkedMesh::open(path, cache);
  SimplifyResult r = simplify(m, nullptr, o);
  m.commit();
  return r;
}

SimplifyFileResult simplify_file(const std::string& in, const std::string& out,
                                 const SimplifyFileOptions& options) {
  const SimplifyOptions& o = options.simplify;
  const uint64_t budget = options.memory_budget ? options.memory_budget : default_memory_budget();
  SimplifyFileResult res;
  if (is_store_dir(in)) {
    if (fs::exists(out)) throw InvalidArgument(out + ": exists already; choose a new store name");
    remove_stale_partials(out);
    const std::string partial = partial_path(out);
    RemoveOnFailure guard{partial};
    clone_store(in, partial);
    res.simplify = simplify_store(partial, budget, o);
    publish(partial, out);
    guard.path.clear();
    return res;
  }
  if (o.keep_levels)
    throw InvalidArgument(
        "simplify: keep_levels keeps the levels in the output store: IN and OUT must be "
        "stores (import first)");
  if (is_store_dir(out) || fs::path(out).extension() == ".mps")
    throw InvalidArgument(
        "simplify: IN and OUT must both be files or both stores (import or export first)");
  const StreamHeader header = read_header(in);
  res.estimated_faces =
      header.face_count ? *header.face_count : fs::file_size(in) / kFileBytesPerFaceMin;
  if (res.estimated_faces * kInMemoryBytesPerFace <= budget) {
    LoadResult l = load_mesh(in);
    res.simplify = simplify(l.mesh, nullptr, o);
    save_mesh(l.mesh, out);  // published when complete
    return res;
  }
  const fs::path dir =
      options.tmp_dir.empty() ? fs::absolute(out).parent_path() : fs::path(options.tmp_dir);
  res.out_of_core = true;
  res.via =
      (dir / (fs::path(out).filename().string() + ".tmp-" + std::to_string(::getpid()) + ".mps"))
          .string();
  RemoveOnFailure guard{res.via};
  ImportOptions io;
  io.memory_budget = budget;
  io.progress = options.import_progress;
  import_mesh(in, res.via, io);
  res.simplify = simplify_store(res.via, budget, o);
  ExportOptions eo;
  eo.memory_budget = budget;
  eo.progress = options.export_progress;
  export_store(res.via, out, eo);
  return res;  // the guard removes the temporary store
}

}  // namespace meshpipe
