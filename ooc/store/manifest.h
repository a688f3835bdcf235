// The manifest of a store (manifest.json): what the store holds and where, for one
// generation. Only the manifest says which chunk files are live.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "core/handles.h"
#include "core/mesh_stream.h"
#include "core/properties.h"
#include "core/types.h"

namespace meshpipe {

/// Version of the store format this build writes and reads. A reader rejects a newer one.
constexpr int kStoreFormatVersion = 1;

/// One chunk as the manifest knows it.
struct ChunkInfo {
  uint32_t id = 0;
  std::string file;         ///< path relative to the store directory, e.g. "chunks/c000012_g3.bin"
  uint64_t file_bytes = 0;  ///< size of the file on disk
  uint64_t raw_bytes = 0;   ///< size of its sections before compression
  uint64_t checksum = 0;    ///< xxHash64 of the whole file
  BBox bounds;              ///< of the chunk's vertices
  uint64_t vertices = 0;    ///< local vertices (seam copies included)
  uint64_t owned_vertices = 0;
  uint64_t faces = 0;
  uint64_t edges = 0;           ///< local edges (border edges included)
  uint64_t owned_edges = 0;     ///< edges counted here (a border edge counts in the lower chunk id)
  uint64_t boundary_edges = 0;  ///< true mesh boundary edges
  uint64_t seam_vertices = 0;
  uint64_t border_halfedges = 0;
};

/// Schema of one user property stored with the chunks.
struct PropertySchema {
  ElementKind kind = ElementKind::Vertex;
  std::string name;
  PropertyType type = PropertyType::Float;
};

/// A selection saved in the store by name: its bitset (ChunkedBitset::serialize) in a file of
/// its own under chunks/, written copy-on-write like the chunks.
struct SavedSelection {
  std::string name;
  ElementKind kind = ElementKind::Vertex;
  std::string file;       ///< relative to the store directory
  uint64_t bytes = 0;     ///< file size
  uint64_t checksum = 0;  ///< xxHash64 of the file
  bool operator==(const SavedSelection& o) const {
    return name == o.name && kind == o.kind && file == o.file && bytes == o.bytes &&
           checksum == o.checksum;
  }
};

/// Node of the spatial partition (kd-tree over face centroids). Inner nodes split `axis` at
/// `split` (left: coordinate < split); leaves have `chunk` >= 0.
struct PartitionNode {
  int axis = -1;
  double split = 0;
  int32_t left = -1, right = -1;
  int32_t chunk = -1;
};

/// One level of the store's level-of-detail hierarchy, as a simplification kept it
/// (SimplifyOptions::keep_levels): the chunks as one pass left them. Level 0 is the input, the
/// last level the result (the store's own chunks). Within a level the chunks meet along their
/// seams as in any store; chunk c of level k holds, at level k + 1, chunk parent[c], whose
/// border with the other chunks of level k + 1 is the same as its children's (the seams
/// between groups stay locked), so any cut through the levels is free of cracks.
struct LodLevel {
  uint64_t faces = 0;     ///< of all its chunks
  uint64_t vertices = 0;  ///< distinct vertices
  /// The largest collapse error up to this level (SimplifyResult::max_error, in the mesh's
  /// units); 0 for the input.
  double error = 0;
  std::vector<ChunkInfo> chunks;  ///< its chunks (files of their own: chunks/l<k>_...)
  /// Per chunk: the largest collapse error that made it, from the input up (at least its
  /// children's: it grows towards the root), in the mesh's units; 0 on the input level. What
  /// a viewer compares with the screen-space error it allows.
  std::vector<double> chunk_error;
  std::vector<uint32_t> parent;  ///< per chunk: its chunk at the next level (empty on the last)
};

/// Everything in manifest.json.
struct Manifest {
  int format_version = kStoreFormatVersion;
  uint64_t generation = 0;
  Precision precision = Precision::Float32;
  BBox bbox;
  uint64_t vertices = 0;  ///< distinct vertices (each seam vertex once)
  uint64_t faces = 0;
  uint64_t edges = 0;  ///< distinct edges
  uint64_t boundary_edges = 0;
  uint64_t seam_vertices = 0;  ///< distinct seam vertices
  FileMetadata source;         ///< what the imported file carried (comments, layouts...)
  std::map<std::string, uint64_t> import_report;  ///< counts of the file as imported
  std::vector<PartitionNode> partition;
  std::vector<ChunkInfo> chunks;  ///< indexed by chunk id
  std::vector<PropertySchema> properties;
  std::vector<SavedSelection> selections;  ///< saved selections, by name
  std::vector<LodLevel> lod;               ///< levels of detail kept, coarser ones later
};

/// Serialize to JSON text.
std::string manifest_to_json(const Manifest& m);
/// Parse JSON text.
/// @param where  file name for messages
/// @throws FormatError naming `where` and what is wrong (bad JSON, missing key, newer version)
Manifest manifest_from_json(const std::string& text, const std::string& where);

/// FileMetadata alone as JSON text (the same object as the manifest's "source").
std::string file_metadata_to_json(const FileMetadata& m);
/// Parse what file_metadata_to_json() wrote.
/// @param where  file name for messages
/// @throws FormatError naming `where` and the bad or missing key
FileMetadata file_metadata_from_json(const std::string& text, const std::string& where);

}  // namespace meshpipe
