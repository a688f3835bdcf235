// HalfedgeMesh::build_from_polygons: bulk construction from an indexed polygon soup with
// non-manifold repair. Edges are found by sorting directed halfedges on their undirected key;
// fans around a vertex are the groups of face corners joined through paired halfedges
// (union-find), and every fan beyond the first becomes its own vertex copy. The same cutting
// rule (split non-manifold edges, then vertices) is the one described by A. Guéziec,
// G. Taubin, F. Lazarus, W. Horn, "Cutting and Stitching: Converting Sets of Polygons to
// Manifold Surfaces", IEEE TVCG 7(2), 2001.
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <numeric>
#include <unordered_map>

#include "core/halfedge_mesh.h"
#include "core/huge_alloc.h"

namespace meshpipe {

namespace {

constexpr uint32_t kNone = Handle::kInvalidIndex;

struct UnionFind {
  HugeVector<uint32_t> parent;
  explicit UnionFind(size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0u); }
  uint32_t find(uint32_t x) {
    while (parent[x] != x) {
      parent[x] = parent[parent[x]];
      x = parent[x];
    }
    return x;
  }
  bool unite(uint32_t a, uint32_t b) {
    a = find(a);
    b = find(b);
    if (a == b) return false;
    if (a < b) std::swap(a, b);
    parent[a] = b;
    return true;
  }
};

}  // namespace

BuildReport HalfedgeMesh::build_from_polygons(const uint64_t* offsets, const uint64_t* indices,
                                              size_t n_faces, std::vector<uint64_t>* face_source,
                                              const std::vector<uint8_t>* keep_fans) {
  if (faces_size() != 0 || edges_size() != 0)
    throw InvalidArgument("build_from_polygons: the mesh already has faces");
  if (has_garbage_) garbage_collection();
  ++edits_;
  BuildReport r;
  const size_t nv0 = vertices_size();
  r.input_vertices = nv0;
  r.input_faces = n_faces;
  if (face_source) face_source->clear();

  // ---- 1. Validate, count arities, drop degenerate faces (repeated index).
  std::vector<uint32_t> kept;  // input face index of each kept face
  kept.reserve(n_faces);
  std::vector<uint64_t> arity_hist;
  std::vector<uint8_t> referenced(nv0, 0);
  uint64_t total_corners = 0;
  {
    std::vector<uint64_t> tmp;
    for (size_t f = 0; f < n_faces; ++f) {
      const uint64_t b = offsets[f], e = offsets[f + 1];
      const uint64_t k = e - b;
      if (e < b) throw InvalidArgument("build_from_polygons: offsets not increasing");
      if (k >= arity_hist.size()) arity_hist.resize(k + 1, 0);
      ++arity_hist[k];
      bool degenerate = k < 3;
      for (uint64_t i = b; i < e; ++i) {
        if (indices[i] >= nv0)
          throw InvalidArgument("build_from_polygons: face " + std::to_string(f) +
                                " refers to vertex " + std::to_string(indices[i]) + " of " +
                                std::to_string(nv0));
        referenced[indices[i]] = 1;
      }
      if (!degenerate) {
        if (k <= 8) {
          for (uint64_t i = b; i < e && !degenerate; ++i)
            for (uint64_t j = i + 1; j < e; ++j)
              if (indices[i] == indices[j]) {
                degenerate = true;
                break;
              }
        } else {
          tmp.assign(indices + b, indices + e);
          std::sort(tmp.begin(), tmp.end());
          degenerate = std::adjacent_find(tmp.begin(), tmp.end()) != tmp.end();
        }
      }
      if (degenerate) {
        ++r.degenerate_faces;
        continue;
      }
      kept.push_back(static_cast<uint32_t>(f));
      total_corners += k;
    }
  }
  if (total_corners >= kNone / 2) throw BudgetError("build_from_polygons: too many corners");
  for (uint64_t k = 0; k < arity_hist.size(); ++k) {
    if (!arity_hist[k]) continue;
    r.arity_counts.emplace_back(static_cast<uint32_t>(k), arity_hist[k]);
    if (k == 3)
      r.faces_by_arity[0] += arity_hist[k];
    else if (k == 4)
      r.faces_by_arity[1] += arity_hist[k];
    else if (k > 4)
      r.faces_by_arity[2] += arity_hist[k];
  }
  for (size_t v = 0; v < nv0; ++v) r.referenced_vertices += referenced[v];
  referenced.clear();
  referenced.shrink_to_fit();

  // Corner arrays of the kept faces: corner c = (face, i) has vertex cv[c] (from-vertex of its
  // outgoing halfedge c), next corner cnext[c], previous corner cprev[c].
  const uint32_t H = static_cast<uint32_t>(total_corners);
  const uint32_t F = static_cast<uint32_t>(kept.size());
  // (the big temporaries on huge pages: their first writes are much of the cost)
  HugeVector<uint32_t> cv(H), cnext(H), cprev(H), cface(H);
  {
    uint32_t c = 0;
    for (uint32_t f = 0; f < F; ++f) {
      const uint64_t b = offsets[kept[f]], k = offsets[kept[f] + 1] - b;
      for (uint64_t i = 0; i < k; ++i) {
        cv[c + i] = static_cast<uint32_t>(indices[b + i]);
        cnext[c + i] = c + static_cast<uint32_t>((i + 1) % k);
        cprev[c + i] = c + static_cast<uint32_t>((i + k - 1) % k);
        cface[c + i] = f;
      }
      c += static_cast<uint32_t>(k);
    }
  }

  // ---- 2. Group directed halfedges by undirected edge.
  HugeVector<std::pair<uint64_t, uint32_t>> keys(H);
  for (uint32_t c = 0; c < H; ++c) {
    uint64_t a = cv[c], b = cv[cnext[c]];
    keys[c] = {(std::min(a, b) << 32) | std::max(a, b), c};
  }
  tbb::parallel_sort(keys.begin(), keys.end());

  HugeVector<uint32_t> twin(H, kNone);
  UnionFind raw_fans(H);  // corners joined through any shared edge (for the raw count)
  UnionFind fans(H);      // corners joined through paired halfedges only
  std::vector<std::pair<uint32_t, uint32_t>> boundary_edges;  // (a, b) of edges used once
  for (uint32_t i = 0; i < H;) {
    uint32_t j = i + 1;
    while (j < H && keys[j].first == keys[i].first) ++j;
    const uint32_t n = j - i;
    ++r.edges;
    if (n == 1) {
      ++r.boundary_edges;
      uint32_t c = keys[i].second;
      boundary_edges.emplace_back(cv[c], cv[cnext[c]]);
    } else {
      if (n > 2) ++r.nonmanifold_edges;
      // Raw fans: join the corners on both ends of every use of this edge.
      const uint32_t c0 = keys[i].second;
      for (uint32_t k = i + 1; k < j; ++k) {
        const uint32_t ck = keys[k].second;
        if (cv[ck] == cv[c0]) {  // same direction
          raw_fans.unite(ck, c0);
          raw_fans.unite(cnext[ck], cnext[c0]);
        } else {
          raw_fans.unite(ck, cnext[c0]);
          raw_fans.unite(cnext[ck], c0);
        }
      }
      // Pair the first two uses with opposite directions; the rest stay boundary.
      uint32_t a = kNone, b = kNone;
      for (uint32_t k = i; k < j && (a == kNone || b == kNone); ++k) {
        const uint32_t ck = keys[k].second;
        if (cv[ck] == cv[c0]) {
          if (a == kNone) a = ck;
        } else if (b == kNone) {
          b = ck;
        }
      }
      if (a != kNone && b != kNone) {
        twin[a] = b;
        twin[b] = a;
        fans.unite(a, cnext[b]);
        fans.unite(b, cnext[a]);
      } else if (n == 2) {
        ++r.inconsistent_edges;
      }
    }
    i = j;
  }
  keys.clear();
  keys.shrink_to_fit();

  // ---- 3. Raw non-manifold vertices, then split every extra fan into a new vertex.
  HugeVector<uint32_t> first_root(nv0, kNone);
  HugeVector<uint8_t> raw_multi(nv0, 0);
  for (uint32_t c = 0; c < H; ++c) {
    const uint32_t v = cv[c], root = raw_fans.find(c);
    if (first_root[v] == kNone)
      first_root[v] = root;
    else if (first_root[v] != root)
      raw_multi[v] = 1;
  }
  for (size_t v = 0; v < nv0; ++v) r.nonmanifold_vertices += raw_multi[v];
  raw_fans.parent.clear();
  raw_fans.parent.shrink_to_fit();

  std::fill(first_root.begin(), first_root.end(), kNone);
  std::unordered_map<uint32_t, uint32_t> extra;  // fan root -> new vertex
  std::vector<uint32_t> origin;                  // new vertex - nv0 -> original vertex
  std::vector<uint8_t> split(nv0, 0);
  // Fan of each corner, kept for vertices that stay joined over several fans.
  std::vector<uint32_t> fan_of;
  if (keep_fans) fan_of.resize(H);
  // A kept vertex keeps its open fans (they may continue in a neighbour chunk); a closed fan
  // of it (a full cone, no boundary) cannot be linked to the others and gets its own copy,
  // unless the vertex has only closed fans.
  std::vector<uint8_t> fan_open, has_open;
  if (keep_fans) {
    fan_open.assign(H, 0);
    has_open.assign(nv0, 0);
    for (uint32_t c = 0; c < H; ++c)
      if (twin[c] == kNone || twin[cprev[c]] == kNone) fan_open[fans.find(c)] = 1;
    for (uint32_t c = 0; c < H; ++c)
      if (fan_open[fans.find(c)]) has_open[cv[c]] = 1;
  }
  auto is_kept = [&](uint32_t v) { return keep_fans && v < keep_fans->size() && (*keep_fans)[v]; };
  // Corner c of vertex v moves to the copy made for its fan (made at the fan's first corner).
  auto move_to_copy = [&](uint32_t c, uint32_t v, uint32_t root) {
    auto [it, inserted] = extra.try_emplace(root, 0u);
    if (inserted) {
      it->second = static_cast<uint32_t>(nv0 + origin.size());
      origin.push_back(v);
      split[v] = 1;
    }
    cv[c] = it->second;
  };
  for (uint32_t c = 0; c < H; ++c) {
    const uint32_t v = cv[c], root = fans.find(c);
    if (keep_fans) fan_of[c] = root;
    if (is_kept(v) && has_open[v]) {
      if (!fan_open[root]) move_to_copy(c, v, root);  // open fans stay joined in v
    } else if (first_root[v] == kNone) {
      first_root[v] = root;
    } else if (first_root[v] != root) {
      move_to_copy(c, v, root);
    }
  }
  for (size_t v = 0; v < nv0; ++v) r.split_vertices += split[v];
  r.vertices_added = origin.size();
  fans.parent.clear();
  fans.parent.shrink_to_fit();
  first_root.clear();
  first_root.shrink_to_fit();

  // Boundary loops and components of the input (before the split), by union-find on vertices.
  {
    UnionFind uf(nv0);
    std::vector<uint8_t> on_boundary(nv0, 0);
    for (auto [a, b] : boundary_edges) {
      uf.unite(a, b);
      on_boundary[a] = on_boundary[b] = 1;
    }
    for (size_t v = 0; v < nv0; ++v)
      if (on_boundary[v] && uf.find(static_cast<uint32_t>(v)) == v) ++r.boundary_loops;
  }
  {
    UnionFind uf(nv0);
    std::vector<uint8_t> used(nv0, 0);
    for (size_t f = 0; f < n_faces; ++f) {
      const uint64_t b = offsets[f], e = offsets[f + 1];
      for (uint64_t i = b; i < e; ++i) {
        used[indices[i]] = 1;
        if (i > b) uf.unite(static_cast<uint32_t>(indices[b]), static_cast<uint32_t>(indices[i]));
      }
    }
    for (size_t v = 0; v < nv0; ++v)
      if (used[v] && uf.find(static_cast<uint32_t>(v)) == v) ++r.components;
  }

  // ---- 4. Create the vertex copies (with their properties) and the halfedge structure.
  for (uint32_t o : origin) {
    vprops_.push_back();
    const size_t to = vprops_.size() - 1;
    for (auto& a : vprops_.arrays()) a->copy_from(*a, o, to);
    vconn_.vector()[to].halfedge = kNone;
  }
  const size_t nv = vertices_size();

  // Edge numbering: paired corners share an edge, an unpaired corner gets one with a boundary
  // opposite. hmap[c] = halfedge of corner c.
  std::vector<uint32_t> hmap(H);
  uint32_t n_edges = 0;
  for (uint32_t c = 0; c < H; ++c) {
    if (twin[c] == kNone || twin[c] > c) {
      hmap[c] = n_edges << 1;
      if (twin[c] != kNone) hmap[twin[c]] = (n_edges << 1) | 1u;
      ++n_edges;
    }
  }
  eprops_.resize(n_edges);
  hprops_.resize(2 * size_t(n_edges));
  fprops_.resize(F);
  auto& hc = hconn_.vector();
  auto& vc = vconn_.vector();
  auto& fc = fconn_.vector();
  std::vector<uint32_t> boundary_out(nv, kNone);  // vertex -> outgoing boundary halfedge
  for (uint32_t c = 0; c < H; ++c) {
    const uint32_t h = hmap[c];
    hc[h].vertex = cv[cnext[c]];
    hc[h].next = hmap[cnext[c]];
    hc[h].prev = hmap[cprev[c]];
    hc[h].face = cface[c];
    vc[cv[c]].halfedge = h;
    if (twin[c] == kNone) {
      // Boundary halfedge opposite c runs from cv[cnext[c]] to cv[c].
      hc[h ^ 1u].vertex = cv[c];
      hc[h ^ 1u].face = kNone;
      boundary_out[cv[cnext[c]]] = h ^ 1u;
    }
  }
  // A vertex kept over several fans has one boundary halfedge in and out per fan: link the
  // fans into one cycle (in of fan i -> out of fan i+1) so circulation visits them all.
  std::unordered_map<uint32_t, std::vector<std::pair<uint32_t, uint32_t>>> multi_in, multi_out;
  if (keep_fans) {
    std::vector<uint32_t> n_out(nv, 0);
    for (uint32_t c = 0; c < H; ++c)
      if (twin[c] == kNone) ++n_out[cv[cnext[c]]];
    for (uint32_t c = 0; c < H; ++c) {
      if (twin[c] != kNone) continue;
      if (n_out[cv[c]] > 1) multi_in[cv[c]].emplace_back(fan_of[c], hmap[c] ^ 1u);
      const uint32_t u = cv[cnext[c]];
      if (n_out[u] > 1) multi_out[u].emplace_back(fan_of[cnext[c]], hmap[c] ^ 1u);
    }
  }
  for (uint32_t c = 0; c < H; ++c) {
    if (twin[c] != kNone) continue;
    if (!multi_in.empty() && multi_in.count(cv[c])) continue;
    const uint32_t b = hmap[c] ^ 1u;          // ends at u = cv[c]
    const uint32_t nb = boundary_out[cv[c]];  // the boundary halfedge leaving u
    hc[b].next = nb;
    hc[nb].prev = b;
  }
  for (auto& [u, ins] : multi_in) {
    auto& outs = multi_out[u];
    std::sort(ins.begin(), ins.end());
    std::sort(outs.begin(), outs.end());
    const size_t k = ins.size();
    for (size_t i = 0; i < k && outs.size() == k; ++i) {
      const uint32_t b = ins[i].second, nb = outs[(i + 1) % k].second;
      hc[b].next = nb;
      hc[nb].prev = b;
    }
  }
  for (size_t v = 0; v < nv; ++v)
    if (boundary_out[v] != kNone) vc[v].halfedge = boundary_out[v];
  // halfedge(f) points to the first corner: the halfedge whose to-vertex is corner 0, i.e. the
  // halfedge of the last corner.
  {
    uint32_t c = 0;
    for (uint32_t f = 0; f < F; ++f) {
      const uint32_t k = static_cast<uint32_t>(offsets[kept[f] + 1] - offsets[kept[f]]);
      fc[f].halfedge = hmap[c + k - 1];
      c += k;
    }
  }
  r.faces_added = F;
  if (face_source) face_source->assign(kept.begin(), kept.end());
  return r;
}

}  // namespace meshpipe
