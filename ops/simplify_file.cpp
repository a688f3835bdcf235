#include "ops/simplify_file.h"

#include <unistd.h>

#include <algorithm>
#include <filesystem>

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

bool is_store_dir(const std::string& p) {
  return fs::is_directory(p) && fs::exists(fs::path(p) / "manifest.json");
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
  ChunkedMesh m = ChunkedMesh::open(path, budget);  // (the mesh's budget bounds the whole run)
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
