// The `meshpipe info` report of a mesh file: counts of the file as read (before any split or
// repair), what the repair did, bounds, time and peak memory.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "core/mesh_stream.h"
#include "core/types.h"
#include "ooc/chunk_cache.h"

namespace meshpipe {

/// The report. Definitions: `edges` are distinct undirected edges of the faces;
/// `boundary_edges` are used by exactly one face; `boundary_loops` are the connected groups of
/// boundary edges; `components` are groups of faces connected through shared vertices;
/// `nonmanifold_edges` are used by more than two faces; `nonmanifold_vertices` have faces that
/// form several edge-connected fans; `degenerate_faces` repeat a vertex index.
struct MeshInfo {
  std::string file;
  std::string format;  ///< e.g. "ply-binary-le", "obj", "stl-binary"
  Precision precision = Precision::Float32;
  uint64_t vertices = 0;
  uint64_t referenced_vertices = 0;
  uint64_t faces = 0;
  std::vector<std::pair<uint32_t, uint64_t>> faces_by_arity;  ///< (arity, count), ascending
  uint64_t edges = 0;
  uint64_t boundary_edges = 0;
  uint64_t boundary_loops = 0;
  uint64_t components = 0;
  uint64_t nonmanifold_edges = 0;
  uint64_t nonmanifold_vertices = 0;
  uint64_t degenerate_faces = 0;
  // What building the halfedge mesh repaired (extra keys of the JSON report).
  uint64_t inconsistent_edges = 0;  ///< edges used twice in the same direction
  uint64_t split_vertices = 0;      ///< vertices split into one copy per fan
  uint64_t vertices_added = 0;      ///< copies created by that split
  uint64_t dropped_faces = 0;       ///< degenerate faces left out of the mesh
  // What the reader counted.
  uint64_t skipped_faces = 0;     ///< bad faces skipped under --lenient
  uint64_t skipped_vertices = 0;  ///< NaN/Inf vertices under --lenient
  uint64_t ignored_lines = 0;     ///< OBJ statements ignored
  uint64_t tristrips = 0;         ///< PLY tristrips expanded
  uint64_t skipped_elements = 0;  ///< PLY elements of unknown kind
  std::vector<std::string> vertex_attributes, face_attributes, corner_attributes;
  std::vector<std::string> warnings;
  BBox bbox;  ///< of all vertices in the file
  // Stores only (info of a .mps directory).
  bool is_store = false;
  uint64_t chunks = 0;
  uint64_t chunk_faces_min = 0, chunk_faces_max = 0;
  double chunk_faces_mean = 0;
  uint64_t seam_vertices = 0;
  uint64_t raw_bytes = 0;  ///< chunk sections before compression
  uint64_t generation = 0;
  /// Levels of detail the store keeps (see LodLevel), finest first: (faces, chunks) of each.
  std::vector<std::pair<uint64_t, uint64_t>> lod_levels;
  uint64_t file_bytes = 0;
  double seconds = 0;
  uint64_t peak_rss_bytes = 0;
};

/// Read `path` (PLY, OBJ or STL) and compute its report.
/// @param options  reader options (lenient, progress)
/// @throws FormatError, IoError as the readers do
MeshInfo mesh_info(const std::string& path, const ReadOptions& options = {});

/// Report of a store (a .mps directory): the same counts, computed chunk by chunk under the
/// memory budget, plus chunk count and size spread, seam vertices, bytes on disk and compression.
/// @param budget  chunk cache bytes; 0 = default_memory_budget()
/// @param cache_stats  if not null, receives the chunk cache statistics of the scan
MeshInfo store_info(const std::string& store_path, uint64_t budget = 0,
                    const ProgressFn& progress = {}, CacheStats* cache_stats = nullptr);

/// The report as one JSON object (keys as in MeshInfo; faces_by_arity as {"3": n, ...}).
std::string to_json(const MeshInfo& info);
/// The report as aligned text lines for a terminal.
std::string to_text(const MeshInfo& info);

}  // namespace meshpipe
