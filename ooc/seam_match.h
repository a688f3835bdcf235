// Seam matching: from what each chunk knows alone (which of its vertices may be shared, by
// global id, and which of its local boundary halfedges run between such vertices) to the seam
// tables that join the chunks. Used by the importer after building the chunks, and by every op
// that changes chunk connectivity (deletion, simplification) to rebuild the tables.
#pragma once

#include <cstdint>
#include <functional>
#include <utility>
#include <vector>

#include "ooc/store/chunk.h"

namespace meshpipe {

/// A local boundary halfedge of a chunk whose two endpoints may be shared with other chunks.
struct SeamBorder {
  uint64_t a = 0, b = 0;  ///< global ids of its endpoints, a < b
  uint32_t chunk = 0;     ///< the chunk
  uint32_t halfedge = 0;  ///< its local halfedge index (a boundary halfedge of the chunk mesh)
  bool forward = false;   ///< true if the halfedge runs a -> b
  bool operator<(const SeamBorder& o) const;
};

/// What one chunk contributes to the matching.
struct SeamRecords {
  /// (local vertex index, global id) of each vertex that may have copies in other chunks.
  std::vector<std::pair<uint32_t, uint64_t>> vertices;
  /// Its local boundary halfedges between two such vertices.
  std::vector<SeamBorder> borders;
};

/// The records of `chunk`: every live vertex for which `may_be_shared(local index)` is true,
/// with its global id, and every local boundary halfedge between two of them.
/// @param chunk          a chunk whose global_ids has one entry per vertex
/// @param may_be_shared  called with local vertex indices; over-approximating is harmless
///                       (a vertex found in one chunk only gets no seam entry)
SeamRecords collect_seam_records(const Chunk& chunk,
                                 const std::function<bool(uint32_t)>& may_be_shared);

/// Figures of one matching.
struct SeamMatchStats {
  uint64_t seam_vertices = 0;      ///< distinct global ids found in two chunks or more
  uint64_t matched_borders = 0;    ///< border pairs joined (edges shared by two chunks)
  uint64_t unmatched_borders = 0;  ///< boundary halfedges between shared vertices left alone
                                   ///< (true boundary running along a seam)
};

/// Build every chunk's seam table from the records of all chunks. A vertex id seen in two
/// chunks or more becomes a seam vertex of each, owned by the lowest chunk id; a border
/// running a -> b in one chunk is joined to one running b -> a in another (first of each in
/// (chunk, halfedge) order when more than two exist; the others are left as true boundary).
/// @param records  one entry per chunk (index = chunk id); emptied as it is consumed, to keep
///                 the peak memory near the size of the records
/// @param stats    if not null, receives the figures
/// @return one seam table per chunk, vertices sorted by local index, borders by halfedge
std::vector<SeamTable> match_seams(std::vector<SeamRecords>& records,
                                   SeamMatchStats* stats = nullptr);

}  // namespace meshpipe
