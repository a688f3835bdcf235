#include "ooc/seam_match.h"

#include <algorithm>
#include <array>
#include <tuple>

namespace meshpipe {

namespace {
template <class V>
void release(V& v) {
  V().swap(v);
}
}  // namespace

bool SeamBorder::operator<(const SeamBorder& o) const {
  return std::tie(a, b, chunk, halfedge) < std::tie(o.a, o.b, o.chunk, o.halfedge);
}

SeamRecords collect_seam_records(const Chunk& chunk,
                                 const std::function<bool(uint32_t)>& may_be_shared) {
  SeamRecords out;
  const HalfedgeMesh& m = chunk.mesh;
  std::vector<uint8_t> shared(m.vertices_size(), 0);
  for (Vertex v : m.vertices()) {
    if (!may_be_shared(v.idx())) continue;
    shared[v.idx()] = 1;
    out.vertices.emplace_back(v.idx(), chunk.global_ids[v.idx()]);
  }
  if (out.vertices.empty()) return out;
  for (Halfedge h : m.halfedges()) {
    if (!m.is_boundary(h)) continue;
    const Vertex u = m.from_vertex(h), w = m.to_vertex(h);
    if (!shared[u.idx()] || !shared[w.idx()]) continue;
    const uint64_t gu = chunk.global_ids[u.idx()], gw = chunk.global_ids[w.idx()];
    out.borders.push_back({std::min(gu, gw), std::max(gu, gw), chunk.id, h.idx(), gu < gw});
  }
  return out;
}

std::vector<SeamTable> match_seams(std::vector<SeamRecords>& records, SeamMatchStats* stats) {
  const uint32_t L = static_cast<uint32_t>(records.size());
  SeamMatchStats st;
  std::vector<std::tuple<uint64_t, uint32_t, uint32_t>> copies;  // global, chunk, local
  std::vector<SeamBorder> borders;
  {
    size_t n_copies = 0, n_borders = 0;
    for (auto& r : records) n_copies += r.vertices.size(), n_borders += r.borders.size();
    copies.reserve(n_copies);
    borders.reserve(n_borders);
  }
  for (uint32_t c = 0; c < L; ++c) {
    for (auto& [l, g] : records[c].vertices) copies.emplace_back(g, c, l);
    borders.insert(borders.end(), records[c].borders.begin(), records[c].borders.end());
    release(records[c].vertices);  // not just clear: these add up over thousands of chunks
    release(records[c].borders);
  }
  std::sort(copies.begin(), copies.end());
  std::sort(borders.begin(), borders.end());
  std::vector<SeamTable> seams(L);
  // Per chunk, entries are collected in global-id order; sorted by local index at the end.
  for (size_t i = 0; i < copies.size();) {
    size_t j = i;
    while (j < copies.size() && std::get<0>(copies[j]) == std::get<0>(copies[i])) ++j;
    if (j - i > 1) {
      ++st.seam_vertices;
      const uint32_t owner = std::get<1>(copies[i]);
      for (size_t k = i; k < j; ++k) {
        SeamTable& s = seams[std::get<1>(copies[k])];
        s.vertex_local.push_back(std::get<2>(copies[k]));
        s.vertex_global.push_back(std::get<0>(copies[k]));
        s.vertex_owner.push_back(owner);
        for (size_t q = i; q < j; ++q)
          if (q != k) s.copy_chunks.push_back(std::get<1>(copies[q]));
        s.copy_offsets.push_back(static_cast<uint32_t>(s.copy_chunks.size()));
      }
    }
    i = j;
  }
  release(copies);
  for (SeamTable& s : seams) {
    const size_t n = s.vertex_local.size();
    if (std::is_sorted(s.vertex_local.begin(), s.vertex_local.end())) continue;
    std::vector<uint32_t> order(n);
    for (uint32_t i = 0; i < n; ++i) order[i] = i;
    std::sort(order.begin(), order.end(),
              [&](uint32_t x, uint32_t y) { return s.vertex_local[x] < s.vertex_local[y]; });
    SeamTable t;
    t.vertex_local.reserve(n);
    t.vertex_global.reserve(n);
    t.vertex_owner.reserve(n);
    t.copy_chunks.reserve(s.copy_chunks.size());
    for (uint32_t i : order) {
      t.vertex_local.push_back(s.vertex_local[i]);
      t.vertex_global.push_back(s.vertex_global[i]);
      t.vertex_owner.push_back(s.vertex_owner[i]);
      t.copy_chunks.insert(t.copy_chunks.end(), s.copy_chunks.begin() + s.copy_offsets[i],
                           s.copy_chunks.begin() + s.copy_offsets[i + 1]);
      t.copy_offsets.push_back(static_cast<uint32_t>(t.copy_chunks.size()));
    }
    s = std::move(t);
  }
  std::vector<std::vector<std::array<uint32_t, 3>>> twins(L);  // (h, chunk, twin h)
  for (size_t i = 0; i < borders.size();) {
    size_t j = i;
    while (j < borders.size() && borders[j].a == borders[i].a && borders[j].b == borders[i].b) ++j;
    // Pair the first forward with the first backward record of another chunk.
    size_t f = j, r = j;
    for (size_t k = i; k < j; ++k) {
      if (borders[k].forward && f == j) f = k;
      if (!borders[k].forward && r == j) r = k;
    }
    if (f < j && r < j && borders[f].chunk != borders[r].chunk) {
      const SeamBorder &x = borders[f], &y = borders[r];
      twins[x.chunk].push_back({x.halfedge, y.chunk, y.halfedge ^ 1u});
      twins[y.chunk].push_back({y.halfedge, x.chunk, x.halfedge ^ 1u});
      ++st.matched_borders;
      st.unmatched_borders += (j - i) - 2;
    } else {
      st.unmatched_borders += j - i;
    }
    i = j;
  }
  release(borders);
  for (uint32_t c = 0; c < L; ++c) {
    auto& t = twins[c];
    std::sort(t.begin(), t.end());
    for (auto& x : t) {
      seams[c].border_halfedge.push_back(x[0]);
      seams[c].twin_chunk.push_back(x[1]);
      seams[c].twin_halfedge.push_back(x[2]);
    }
    release(t);
  }
  if (stats) *stats = st;
  return seams;
}

}  // namespace meshpipe
