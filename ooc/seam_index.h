// SeamIndex: what chunk-wide operations on selections need to know about seams, gathered once
// per mesh connectivity: the element counts of every chunk (the selection layout), which
// elements are non-canonical copies, and the groups of copies that must carry the same bit.
//
// A vertex on a seam has a copy in each chunk using it; all copies form a group whose first
// member is the owner (the canonical copy). An edge on a chunk border exists in both chunks
// (as a face halfedge plus a local boundary "border" halfedge); the copy in the lower chunk id
// is canonical. Border halfedges are never canonical: their twin face halfedge in the
// neighbour chunk stands for them. Its size is proportional to the seams, not to the mesh.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/handles.h"

namespace meshpipe {

struct Chunk;

struct SeamIndex {
  /// Element storage sizes per chunk (the layout of selections), by ElementKind.
  std::vector<uint64_t> sizes[4];

  /// A member of a copy group: (chunk, local index).
  struct Member {
    uint32_t chunk, local;
  };
  /// Vertex copy groups: members of group g are vertex_members[vertex_offsets[g] ..
  /// vertex_offsets[g+1]), the owner first, then by chunk id.
  std::vector<uint64_t> vertex_offsets{0};
  std::vector<Member> vertex_members;
  /// Border edge pairs: (lower chunk, its local edge), (higher chunk, its local edge).
  std::vector<std::pair<Member, Member>> edge_pairs;

  /// Per chunk, sorted local indices of non-canonical vertex copies / edge copies, and of
  /// border halfedges (never selected).
  std::vector<std::vector<uint32_t>> foreign_vertices, foreign_edges, border_halfedges;

  /// Per chunk, for each border halfedge (in border_halfedges order): the face (in that chunk)
  /// of its own opposite face halfedge, and the twin's chunk and face on the other side.
  struct BorderFaces {
    uint32_t own_face, twin_chunk, twin_face;
  };
  std::vector<std::vector<BorderFaces>> border_faces;

  /// Per chunk, sorted (local vertex, group) of its seam vertices and (local edge, index in
  /// edge_pairs) of its border edges: to reach the other copies of one element.
  std::vector<std::vector<std::pair<uint32_t, uint32_t>>> vertex_group_of, edge_pair_of;

  size_t n_chunks() const { return sizes[0].size(); }
  size_t n_vertex_groups() const { return vertex_offsets.size() - 1; }
  const std::vector<uint64_t>& layout(ElementKind k) const { return sizes[int(k)]; }
  /// The non-canonical elements of kind `k` in `chunk` (sorted); halfedges: border halfedges.
  const std::vector<uint32_t>& non_canonical(ElementKind k, uint32_t chunk) const;
  /// True if (chunk, local) of kind `k` is canonical.
  bool is_canonical(ElementKind k, uint32_t chunk, uint32_t local) const;
  /// Bytes held.
  size_t memory_bytes() const;

  /// Gather the index of a chunked mesh in one pass over its chunks.
  /// @param n_chunks        how many chunks it has
  /// @param for_each_chunk  calls its argument on every chunk (in parallel if it likes:
  ///                        ChunkedMesh::for_each_chunk, within the mesh's budget)
  /// @param where           names the mesh in errors ("store", "mesh")
  /// @throws InvalidArgument if an in-memory chunk has deleted elements (garbage-collect
  ///         first); CorruptError if seam tables disagree
  static SeamIndex build(
      uint32_t n_chunks,
      const std::function<void(const std::function<void(const Chunk&)>&)>& for_each_chunk,
      const std::string& where);
};

}  // namespace meshpipe
