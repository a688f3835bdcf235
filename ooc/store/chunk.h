// A chunk of a stored mesh: a spatial piece with its own halfedge mesh, the global ids of its
// vertices and its seam table (how it joins its neighbours).
//
// Every face lives in exactly one chunk. A vertex used by faces of several chunks (a seam
// vertex) has a copy in each of them; all copies share one 64-bit global id and exactly one
// chunk, the owner, counts and iterates it. A chunk border halfedge is a boundary halfedge of
// the chunk's local mesh that is not a true boundary of the whole mesh: its twin, the face
// halfedge running in the same direction in the neighbouring chunk, is in the seam table.
#pragma once

#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "core/halfedge_mesh.h"

namespace meshpipe {

/// Global vertex ids: input vertex index for vertices read from a file; vertices created later
/// (copies made by a local non-manifold split, new vertices of an op) get
/// kLocalIdBit | chunk << 32 | local index, unique within the store.
constexpr uint64_t kLocalIdBit = uint64_t(1) << 63;
inline uint64_t local_global_id(uint32_t chunk, uint32_t local) {
  return kLocalIdBit | (uint64_t(chunk) << 32) | local;
}

/// How one chunk joins its neighbours.
struct SeamTable {
  // ---- seam vertices, sorted by local index
  std::vector<uint32_t> vertex_local;   ///< local vertex index in this chunk
  std::vector<uint64_t> vertex_global;  ///< global id (also in Chunk::global_ids)
  std::vector<uint32_t> vertex_owner;   ///< the chunk that owns the vertex
  /// The other chunks holding a copy of seam vertex i:
  /// copy_chunks[copy_offsets[i] .. copy_offsets[i+1]). copy_offsets has size()+1 entries.
  std::vector<uint32_t> copy_offsets{0};
  std::vector<uint32_t> copy_chunks;

  // ---- border halfedges, sorted by local halfedge index
  std::vector<uint32_t> border_halfedge;  ///< local boundary halfedge that lies on a seam
  std::vector<uint32_t> twin_chunk;       ///< the neighbouring chunk
  std::vector<uint32_t> twin_halfedge;    ///< its face halfedge running the same direction

  size_t n_seam_vertices() const { return vertex_local.size(); }
  /// Append seam vertex `i` of `from` (its global id, owner and copies) as local vertex
  /// `local`; the caller keeps vertex_local sorted.
  void append_vertex(uint32_t local, const SeamTable& from, size_t i) {
    vertex_local.push_back(local);
    vertex_global.push_back(from.vertex_global[i]);
    vertex_owner.push_back(from.vertex_owner[i]);
    copy_chunks.insert(copy_chunks.end(), from.copy_chunks.begin() + from.copy_offsets[i],
                       from.copy_chunks.begin() + from.copy_offsets[i + 1]);
    copy_offsets.push_back(static_cast<uint32_t>(copy_chunks.size()));
  }
  size_t n_border_halfedges() const { return border_halfedge.size(); }

  /// Index of local vertex `v` among the seam vertices, or -1.
  int64_t find_vertex(uint32_t v) const {
    auto it = std::lower_bound(vertex_local.begin(), vertex_local.end(), v);
    return (it != vertex_local.end() && *it == v) ? it - vertex_local.begin() : -1;
  }
  /// Index of local halfedge `h` among the border halfedges, or -1.
  int64_t find_border(uint32_t h) const {
    auto it = std::lower_bound(border_halfedge.begin(), border_halfedge.end(), h);
    return (it != border_halfedge.end() && *it == h) ? it - border_halfedge.begin() : -1;
  }
  bool operator==(const SeamTable& o) const {
    return vertex_local == o.vertex_local && vertex_global == o.vertex_global &&
           vertex_owner == o.vertex_owner && copy_offsets == o.copy_offsets &&
           copy_chunks == o.copy_chunks && border_halfedge == o.border_halfedge &&
           twin_chunk == o.twin_chunk && twin_halfedge == o.twin_halfedge;
  }
};

/// One chunk, decoded.
struct Chunk {
  uint32_t id = 0;
  HalfedgeMesh mesh;                 ///< handles carry `id` as chunk id
  std::vector<uint64_t> global_ids;  ///< one per local vertex (vertices_size())
  SeamTable seams;

  explicit Chunk(uint32_t chunk_id = 0) : id(chunk_id), mesh(chunk_id) {}

  /// True if local vertex `v` is counted here (not a seam copy owned by another chunk).
  bool owns(Vertex v) const {
    int64_t s = seams.find_vertex(v.idx());
    return s < 0 || seams.vertex_owner[s] == id;
  }
  /// Bytes this chunk takes in memory once decoded (for the cache budget).
  size_t memory_bytes() const;
};

}  // namespace meshpipe
