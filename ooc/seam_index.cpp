#include "ooc/seam_index.h"

#include <algorithm>
#include <mutex>
#include <tuple>

#include "core/error.h"
#include "ooc/store/chunk.h"

namespace meshpipe {

const std::vector<uint32_t>& SeamIndex::non_canonical(ElementKind k, uint32_t chunk) const {
  static const std::vector<uint32_t> none;
  switch (k) {
    case ElementKind::Vertex:
      return foreign_vertices[chunk];
    case ElementKind::Edge:
      return foreign_edges[chunk];
    case ElementKind::Halfedge:
      return border_halfedges[chunk];
    default:
      return none;
  }
}

bool SeamIndex::is_canonical(ElementKind k, uint32_t chunk, uint32_t local) const {
  const auto& v = non_canonical(k, chunk);
  return !std::binary_search(v.begin(), v.end(), local);
}

size_t SeamIndex::memory_bytes() const {
  size_t b = sizeof(*this) + vertex_offsets.capacity() * 8 + vertex_members.capacity() * 8 +
             edge_pairs.capacity() * 16;
  for (auto& s : sizes) b += s.capacity() * 8;
  for (size_t c = 0; c < foreign_vertices.size(); ++c)
    b += (foreign_vertices[c].capacity() + foreign_edges[c].capacity() +
          border_halfedges[c].capacity()) *
             4 +
         border_faces[c].capacity() * sizeof(BorderFaces) +
         (vertex_group_of[c].capacity() + edge_pair_of[c].capacity()) * 8;
  return b;
}

SeamIndex SeamIndex::build(
    uint32_t n_chunks,
    const std::function<void(const std::function<void(const Chunk&)>&)>& for_each_chunk,
    const std::string& where) {
  const uint32_t L = n_chunks;
  SeamIndex ix;
  for (auto& s : ix.sizes) s.assign(L, 0);
  ix.foreign_vertices.resize(L);
  ix.foreign_edges.resize(L);
  ix.border_halfedges.resize(L);
  ix.border_faces.resize(L);
  ix.vertex_group_of.resize(L);
  ix.edge_pair_of.resize(L);
  // Per chunk: (global id, chunk, local, is owner) of each seam copy; border twins.
  struct Copy {
    uint64_t global;
    uint32_t chunk, local;
    bool owner;
  };
  std::vector<std::vector<Copy>> copies(L);
  struct Twin {
    uint32_t halfedge, twin_chunk, twin_halfedge, own_face;
  };
  std::vector<std::vector<Twin>> twins(L);
  for_each_chunk([&](const Chunk& ch) {
    const uint32_t c = ch.id;
    const HalfedgeMesh& m = ch.mesh;
    if (m.has_garbage())
      throw InvalidArgument("the mesh has deleted elements: call garbage_collection() first");
    ix.sizes[int(ElementKind::Vertex)][c] = m.vertices_size();
    ix.sizes[int(ElementKind::Halfedge)][c] = m.halfedges_size();
    ix.sizes[int(ElementKind::Edge)][c] = m.edges_size();
    ix.sizes[int(ElementKind::Face)][c] = m.faces_size();
    const SeamTable& s = ch.seams;
    auto& cp = copies[c];
    for (size_t i = 0; i < s.n_seam_vertices(); ++i) {
      if (s.copy_offsets[i + 1] == s.copy_offsets[i]) continue;  // no other copy
      const bool own = s.vertex_owner[i] == c;
      cp.push_back({s.vertex_global[i], c, s.vertex_local[i], own});
      if (!own) ix.foreign_vertices[c].push_back(s.vertex_local[i]);
    }
    std::sort(ix.foreign_vertices[c].begin(), ix.foreign_vertices[c].end());
    for (size_t i = 0; i < s.n_border_halfedges(); ++i) {
      const uint32_t h = s.border_halfedge[i];
      const Face f = m.face(Halfedge(c, h ^ 1u));
      twins[c].push_back({h, s.twin_chunk[i], s.twin_halfedge[i], f.idx()});
      ix.border_halfedges[c].push_back(h);
      if (s.twin_chunk[i] < c) ix.foreign_edges[c].push_back(h >> 1);
    }
    std::sort(ix.foreign_edges[c].begin(), ix.foreign_edges[c].end());
  });
  // Vertex groups by global id.
  {
    std::vector<Copy> all;
    size_t n = 0;
    for (auto& v : copies) n += v.size();
    all.reserve(n);
    for (auto& v : copies) {
      all.insert(all.end(), v.begin(), v.end());
      std::vector<Copy>().swap(v);
    }
    std::sort(all.begin(), all.end(), [](const Copy& a, const Copy& b) {
      return std::tie(a.global, a.chunk, a.local) < std::tie(b.global, b.chunk, b.local);
    });
    ix.vertex_members.reserve(all.size());
    for (size_t i = 0; i < all.size();) {
      size_t j = i;
      while (j < all.size() && all[j].global == all[i].global) ++j;
      size_t owner = j;
      for (size_t k = i; k < j; ++k)
        if (all[k].owner) owner = k;
      if (owner == j)
        throw CorruptError(where, all[i].chunk, "seams",
                           "no chunk owns global vertex " + std::to_string(all[i].global));
      ix.vertex_members.push_back({all[owner].chunk, all[owner].local});
      for (size_t k = i; k < j; ++k)
        if (k != owner) ix.vertex_members.push_back({all[k].chunk, all[k].local});
      ix.vertex_offsets.push_back(ix.vertex_members.size());
      const uint32_t g = static_cast<uint32_t>(ix.vertex_offsets.size() - 2);
      for (size_t k = i; k < j; ++k) ix.vertex_group_of[all[k].chunk].emplace_back(all[k].local, g);
      i = j;
    }
  }
  // Border edge pairs and the faces on both sides of each border.
  for (uint32_t c = 0; c < L; ++c) {
    auto& bf = ix.border_faces[c];
    bf.reserve(twins[c].size());
    for (const Twin& t : twins[c]) {
      if (t.twin_chunk >= L)
        throw CorruptError(where, c, "seams", "border twin in a chunk that does not exist");
      // The twin chunk's own record of this edge is its border halfedge twin_halfedge ^ 1.
      const auto& other = twins[t.twin_chunk];
      auto it = std::lower_bound(other.begin(), other.end(), t.twin_halfedge ^ 1u,
                                 [](const Twin& x, uint32_t h) { return x.halfedge < h; });
      if (it == other.end() || it->halfedge != (t.twin_halfedge ^ 1u) || it->twin_chunk != c)
        throw CorruptError(where, c, "seams",
                           "border halfedge " + std::to_string(t.halfedge) +
                               " has no matching record in chunk " + std::to_string(t.twin_chunk));
      bf.push_back({t.own_face, t.twin_chunk, it->own_face});
      if (c < t.twin_chunk)
        ix.edge_pairs.push_back({{c, t.halfedge >> 1}, {t.twin_chunk, it->halfedge >> 1}});
    }
  }
  for (uint32_t p = 0; p < ix.edge_pairs.size(); ++p) {
    ix.edge_pair_of[ix.edge_pairs[p].first.chunk].emplace_back(ix.edge_pairs[p].first.local, p);
    ix.edge_pair_of[ix.edge_pairs[p].second.chunk].emplace_back(ix.edge_pairs[p].second.local, p);
  }
  for (uint32_t c = 0; c < L; ++c) {
    std::sort(ix.vertex_group_of[c].begin(), ix.vertex_group_of[c].end());
    std::sort(ix.edge_pair_of[c].begin(), ix.edge_pair_of[c].end());
  }
  return ix;
}

}  // namespace meshpipe
