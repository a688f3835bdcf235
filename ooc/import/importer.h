// Streaming import of a PLY, OBJ or STL file of any size into a chunked store, in bounded
// memory.
//
// Passes: (1) stream the file: vertex records to a temporary file, face records to another;
// (2) sample face centroids and build a kd-tree whose leaves hold about `chunk_faces` faces;
// (3) route every face to its leaf's bucket on disk, and mark for every vertex which leaves use
// it (vertices used by several leaves are seam vertices); unreferenced vertices go to the leaf
// containing them; (4) build each leaf's halfedge mesh in parallel, find its seam vertices and
// border halfedges (seam records, written to disk), match borders across chunks one range of
// global ids at a time, and write the chunks; then commit.
// Vertex records are looked up through bounded page caches, never by loading the whole array;
// what each pass holds is charged to the one memory budget (see importer.cpp).
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "core/mesh_stream.h"

namespace meshpipe {

/// Options of import_mesh().
struct ImportOptions {
  /// Bytes of memory the import may use (page caches, buckets, chunks being built and kept,
  /// seam records being matched); 0 = default_memory_budget(). Peak RSS stays within this plus
  /// a small constant (the runtime, I/O buffers) whatever the input size.
  uint64_t memory_budget = 0;
  /// Target faces per chunk (kd-tree leaves hold about this many, at most twice).
  uint32_t chunk_faces = 131072;
  /// Folder for temporary files; empty = a folder beside the store. Removed at the end, on
  /// failure and on cancellation.
  std::string tmp_dir;
  /// Reader options (lenient...). Its progress callback is ignored: use `progress`.
  ReadOptions read;
  /// Fraction done over all passes; returning false cancels (throws Cancelled after removing
  /// the temporary files and the unfinished store).
  ProgressFn progress;
};

/// What an import did.
struct ImportReport {
  uint64_t input_vertices = 0, input_faces = 0;  ///< as read from the file
  uint64_t vertices = 0;                         ///< distinct vertices in the store
  uint64_t faces = 0;                            ///< faces in the store
  uint64_t edges = 0;                            ///< distinct edges
  uint64_t boundary_edges = 0;                   ///< true boundary edges
  uint64_t chunks = 0;
  uint64_t seam_vertices = 0;  ///< distinct vertices shared by several chunks
  uint64_t border_edges = 0;   ///< edges shared by two chunks
  uint64_t min_chunk_faces = 0, max_chunk_faces = 0;
  uint64_t degenerate_faces = 0;   ///< dropped
  uint64_t nonmanifold_edges = 0;  ///< found inside chunks
  uint64_t split_vertices = 0;     ///< split inside chunks
  uint64_t unmatched_borders = 0;  ///< chunk-boundary halfedges between seam vertices with no
                                   ///< partner (true boundary along a seam)
  uint64_t bytes_on_disk = 0;      ///< chunk files
  uint64_t raw_bytes = 0;          ///< their sections before compression
  uint64_t temp_bytes = 0;         ///< largest temporary space used
  /// Ranges of global ids the seam matching was split into, so that each range's records fit
  /// the budget (1 unless the seam records are large next to the budget).
  uint64_t match_ranges = 0;
  ReadStats read;
  /// Wall time of each pass: spool, sample, route, build, match, write.
  std::vector<std::pair<std::string, double>> pass_seconds;
  double seconds = 0;
  uint64_t peak_rss_bytes = 0;
};

/// Import `input` (PLY, OBJ, STL) into a new store at `store_path` (must not exist).
/// @throws FormatError / IoError as the readers do; InvalidArgument if the store exists;
///         Cancelled. On any failure the unfinished store and temporaries are removed.
ImportReport import_mesh(const std::string& input, const std::string& store_path,
                         const ImportOptions& options = {});

}  // namespace meshpipe
