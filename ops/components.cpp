// Connected components of out-of-core meshes: union-find inside each chunk, then one union-find
// over the per-chunk components joined at seam vertices, the two-phase seam exchange of
// DESIGN.md (as in external-memory component labelling, e.g. J. S. Vitter, "External memory
// algorithms and data structures", ACM Computing Surveys 33(2), 2001). The small-component
// selection reproduces Listing 8 of the MeshPipe prototype paper.
#include "ops/components.h"

#include <algorithm>
#include <atomic>
#include <numeric>

namespace meshpipe {

namespace {

struct UnionFind {
  std::vector<uint32_t> parent;
  explicit UnionFind(size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0u); }
  uint32_t find(uint32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(uint32_t a, uint32_t b) {
    a = find(a), b = find(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  }
};

/// Local component of every vertex of a chunk (0..k-1 in order of first vertex), or ~0 for a
/// deleted vertex; returns k.
uint32_t local_labels(const HalfedgeMesh& m, std::vector<uint32_t>& label) {
  UnionFind uf(m.vertices_size());
  for (Edge e : m.edges()) {
    const Halfedge h = m.halfedge(e, 0);
    uf.unite(m.from_vertex(h).idx(), m.to_vertex(h).idx());
  }
  label.assign(m.vertices_size(), ~0u);
  std::vector<uint32_t> root_label(m.vertices_size(), ~0u);
  uint32_t k = 0;
  for (Vertex v : m.vertices()) {
    const uint32_t r = uf.find(v.idx());
    if (root_label[r] == ~0u) root_label[r] = k++;
    label[v.idx()] = root_label[r];
  }
  return k;
}

/// What pass 1 learns of one chunk.
struct ChunkComponents {
  uint32_t k = 0;
  std::vector<uint64_t> faces, owned_vertices, min_global;
  std::vector<uint8_t> touched;                     // flood: touched by the selection
  std::vector<std::pair<uint32_t, uint32_t>> seam;  // (local seam vertex, local component)
};

/// The global labelling: per chunk, local component -> global label.
struct Labelling {
  std::vector<std::vector<uint32_t>> global;  // [chunk][local comp]
  ComponentsResult result;
  std::vector<uint8_t> touched;  // per global label
};

Labelling label_components(const ChunkedMesh& mesh, const SeamIndex& ix, const Selection* sel,
                           const ProgressFn& progress) {
  const uint32_t L = static_cast<uint32_t>(mesh.n_chunks());
  std::vector<ChunkComponents> cc(L);
  ProgressFn p1;
  if (progress) p1 = [&](double f) { return progress(0.5 * f); };
  mesh.for_each_chunk(
      [&](const Chunk& ch) {
        const HalfedgeMesh& m = ch.mesh;
        ChunkComponents& r = cc[ch.id];
        std::vector<uint32_t> label;
        r.k = local_labels(m, label);
        r.faces.assign(r.k, 0);
        r.owned_vertices.assign(r.k, 0);
        r.min_global.assign(r.k, ~uint64_t(0));
        for (Vertex v : m.vertices()) {
          const uint32_t l = label[v.idx()];
          r.owned_vertices[l] += ch.owns(v);
          r.min_global[l] = std::min(r.min_global[l], ch.global_ids[v.idx()]);
        }
        for (Face f : m.faces()) ++r.faces[label[m.to_vertex(m.halfedge(f)).idx()]];
        const SeamTable& s = ch.seams;
        for (size_t i = 0; i < s.n_seam_vertices(); ++i)
          r.seam.emplace_back(s.vertex_local[i], label[s.vertex_local[i]]);
        if (sel) {
          r.touched.assign(r.k, 0);
          const std::vector<uint8_t> bits = sel->bits().to_mask(ch.id);
          switch (sel->kind()) {
            case ElementKind::Vertex:
              for (Vertex v : m.vertices())
                if (bits[v.idx()]) r.touched[label[v.idx()]] = 1;
              break;
            case ElementKind::Halfedge:
              for (Halfedge h : m.halfedges())
                if (bits[h.idx()]) r.touched[label[m.to_vertex(h).idx()]] = 1;
              break;
            case ElementKind::Edge:
              for (Edge e : m.edges())
                if (bits[e.idx()]) r.touched[label[m.to_vertex(m.halfedge(e, 0)).idx()]] = 1;
              break;
            case ElementKind::Face:
              for (Face f : m.faces())
                if (bits[f.idx()]) r.touched[label[m.to_vertex(m.halfedge(f)).idx()]] = 1;
              break;
          }
        }
      },
      p1);
  // Merge per-chunk components through the seam vertex groups.
  std::vector<uint64_t> offset(L + 1, 0);
  for (uint32_t c = 0; c < L; ++c) offset[c + 1] = offset[c] + cc[c].k;
  if (offset[L] >= 0xffffffffull) throw InvalidArgument("too many components per chunk");
  UnionFind uf(offset[L]);
  auto comp_of = [&](const SeamIndex::Member& mb) -> uint32_t {
    const auto& s = cc[mb.chunk].seam;
    auto it = std::lower_bound(s.begin(), s.end(), std::make_pair(mb.local, 0u));
    if (it == s.end() || it->first != mb.local)
      throw InvalidArgument("seam index and chunk seam table disagree");
    return static_cast<uint32_t>(offset[mb.chunk] + it->second);
  };
  for (size_t g = 0; g < ix.n_vertex_groups(); ++g) {
    const uint32_t a = comp_of(ix.vertex_members[ix.vertex_offsets[g]]);
    for (uint64_t i = ix.vertex_offsets[g] + 1; i < ix.vertex_offsets[g + 1]; ++i)
      uf.unite(a, comp_of(ix.vertex_members[i]));
  }
  // Sum per root, then order roots by smallest global id.
  const size_t K = offset[L];
  std::vector<uint64_t> faces(K, 0), verts(K, 0), ming(K, ~uint64_t(0));
  std::vector<uint8_t> touched(K, 0);
  for (uint32_t c = 0; c < L; ++c)
    for (uint32_t l = 0; l < cc[c].k; ++l) {
      const uint32_t r = uf.find(static_cast<uint32_t>(offset[c] + l));
      faces[r] += cc[c].faces[l];
      verts[r] += cc[c].owned_vertices[l];
      ming[r] = std::min(ming[r], cc[c].min_global[l]);
      if (sel && cc[c].touched[l]) touched[r] = 1;
    }
  std::vector<uint32_t> roots;
  for (uint32_t i = 0; i < K; ++i)
    if (uf.find(i) == i) roots.push_back(i);
  std::sort(roots.begin(), roots.end(), [&](uint32_t a, uint32_t b) {
    return std::make_pair(ming[a], a) < std::make_pair(ming[b], b);
  });
  std::vector<uint32_t> label_of_root(K, ~0u);
  Labelling out;
  out.result.n_components = roots.size();
  for (uint32_t i = 0; i < roots.size(); ++i) {
    const uint32_t r = roots[i];
    label_of_root[r] = i;
    out.result.n_faces.push_back(faces[r]);
    out.result.n_vertices.push_back(verts[r]);
    out.result.first_vertex_global_id.push_back(ming[r]);
    out.touched.push_back(touched[r]);
  }
  out.global.resize(L);
  for (uint32_t c = 0; c < L; ++c) {
    out.global[c].resize(cc[c].k);
    for (uint32_t l = 0; l < cc[c].k; ++l)
      out.global[c][l] = label_of_root[uf.find(static_cast<uint32_t>(offset[c] + l))];
  }
  return out;
}

}  // namespace

ComponentsResult connected_components(const ChunkedMesh& mesh, const ProgressFn& progress) {
  auto ix = mesh.seam_index();
  return label_components(mesh, *ix, nullptr, progress).result;
}

ComponentsResult connected_components(ChunkedMesh& mesh, const ComponentsOptions& opt) {
  auto ix = mesh.seam_index();
  const bool write = !opt.vertex_property.empty() || !opt.face_property.empty();
  ProgressFn p1;
  if (opt.progress) p1 = [&](double f) { return opt.progress(write ? 0.5 * f : f); };
  Labelling lab = label_components(mesh, *ix, nullptr, p1);
  if (!write) return lab.result;
  ProgressFn p2;
  if (opt.progress) p2 = [&](double f) { return opt.progress(0.5 + 0.5 * f); };
  mesh.for_each_chunk_mut(
      [&](Chunk& ch) {
        HalfedgeMesh& m = ch.mesh;
        std::vector<uint32_t> label;
        local_labels(m, label);
        const auto& g = lab.global[ch.id];
        if (!opt.vertex_property.empty()) {
          auto p = m.vertex_property<int>(opt.vertex_property, -1);
          for (Vertex v : m.vertices()) p[v] = static_cast<int>(g[label[v.idx()]]);
        }
        if (!opt.face_property.empty()) {
          auto p = m.face_property<int>(opt.face_property, -1);
          for (Face f : m.faces())
            p[f] = static_cast<int>(g[label[m.to_vertex(m.halfedge(f)).idx()]]);
        }
      },
      p2);
  return lab.result;
}

void flood_selection(const ChunkedMesh& mesh, Selection& sel, const ProgressFn& progress) {
  auto ix = mesh.seam_index();
  check_selection(*ix, sel, "flood");
  Labelling lab = label_components(mesh, *ix, &sel, progress);
  const ElementKind k = sel.kind();
  Selection out = empty_selection(*ix, k);
  ProgressFn p2;
  if (progress) p2 = [&](double f) { return progress(0.5 + 0.5 * f); };
  detail::fill_selection(
      mesh, *ix, out,
      [&](const Chunk& ch, std::vector<uint8_t>& mask) {
        const HalfedgeMesh& m = ch.mesh;
        std::vector<uint32_t> label;
        local_labels(m, label);
        const auto& g = lab.global[ch.id];
        auto in = [&](Vertex v) -> uint8_t { return lab.touched[g[label[v.idx()]]]; };
        switch (k) {
          case ElementKind::Vertex:
            for (Vertex v : m.vertices()) mask[v.idx()] = in(v);
            break;
          case ElementKind::Halfedge:
            for (Halfedge h : m.halfedges()) mask[h.idx()] = in(m.to_vertex(h));
            break;
          case ElementKind::Edge:
            for (Edge e : m.edges()) mask[e.idx()] = in(m.to_vertex(m.halfedge(e, 0)));
            break;
          case ElementKind::Face:
            for (Face f : m.faces()) mask[f.idx()] = in(m.to_vertex(m.halfedge(f)));
            break;
        }
      },
      true, CopyRule::Owner, p2);
  sel = std::move(out);
}

Selection select_small_components(const ChunkedMesh& mesh, uint64_t min_faces,
                                  uint64_t min_vertices, const ProgressFn& progress) {
  auto ix = mesh.seam_index();
  Labelling lab = label_components(mesh, *ix, nullptr, progress);
  std::vector<uint8_t> small(lab.result.n_components, 0);
  for (size_t i = 0; i < small.size(); ++i)
    small[i] = (min_faces && lab.result.n_faces[i] < min_faces) ||
               (min_vertices && lab.result.n_vertices[i] < min_vertices);
  Selection out = empty_selection(*ix, ElementKind::Vertex);
  ProgressFn p2;
  if (progress) p2 = [&](double f) { return progress(0.5 + 0.5 * f); };
  detail::fill_selection(
      mesh, *ix, out,
      [&](const Chunk& ch, std::vector<uint8_t>& mask) {
        std::vector<uint32_t> label;
        local_labels(ch.mesh, label);
        const auto& g = lab.global[ch.id];
        for (Vertex v : ch.mesh.vertices()) mask[v.idx()] = small[g[label[v.idx()]]];
      },
      true, CopyRule::Owner, p2);
  return out;
}

}  // namespace meshpipe
