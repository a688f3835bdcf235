// Streaming export of a store to a PLY, OBJ or STL file: seam copies are welded into one vertex
// each, every property the format can hold is written.
#pragma once

#include <cstdint>
#include <string>

#include "core/mesh_stream.h"
#include "ooc/chunk_cache.h"
#include "ooc/io/mesh_io.h"

namespace meshpipe {

/// What an export wrote.
struct ExportReport {
  uint64_t vertices = 0;
  uint64_t faces = 0;
  double seconds = 0;
  CacheStats cache;  ///< statistics of the chunk cache used
};

/// Options of export_store().
struct ExportOptions {
  WriteOptions write;  ///< format options of the output file
  /// Bytes of memory the export may use: the seam weld map and the batch buffers are charged
  /// to it and the chunk cache gets the rest; 0 = default_memory_budget(). Peak RSS stays
  /// within this plus a small constant (the runtime, the writer's buffer).
  uint64_t memory_budget = 0;
  ProgressFn progress;  ///< fraction done; false cancels (throws Cancelled)
};

/// Write the store at `store_path` to `out` (format from its extension). Vertices come chunk by
/// chunk (each seam vertex once, from its owner), then faces chunk by chunk. Memory: see
/// ExportOptions::memory_budget; the weld map (16 bytes per distinct seam vertex) is the one
/// part that grows with the store.
/// @throws IoError, CorruptError, Cancelled; a half-written output is removed on failure
ExportReport export_store(const std::string& store_path, const std::string& out,
                          const ExportOptions& options = {});

}  // namespace meshpipe
