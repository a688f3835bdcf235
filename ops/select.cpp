// Selection builders over chunked meshes. The selection system follows the MeshPipe prototype:
// "MeshPipe: a Python-based tool for easy automation and demonstration of geometry processing
// pipelines" (listings 2 and 7); selections are stored as chunked bitsets (core/selection.h).
#include "ops/select.h"

#include <algorithm>
#include <cstring>

namespace meshpipe {

namespace detail {

size_t storage_size(const HalfedgeMesh& m, ElementKind k) {
  switch (k) {
    case ElementKind::Vertex:
      return m.vertices_size();
    case ElementKind::Halfedge:
      return m.halfedges_size();
    case ElementKind::Edge:
      return m.edges_size();
    default:
      return m.faces_size();
  }
}

void fill_selection(const ChunkedMesh& mesh, const SeamIndex& index, Selection& out,
                    const std::function<void(const Chunk&, std::vector<uint8_t>&)>& fn,
                    bool parallel, CopyRule rule, const ProgressFn& progress) {
  const ElementKind k = out.kind();
  auto body = [&](const Chunk& ch) {
    std::vector<uint8_t> mask(storage_size(ch.mesh, k), 0);
    if (mask.size() != out.bits().chunk_size(ch.id))
      throw InvalidArgument("the mesh changed while a selection was being built");
    fn(ch, mask);
    if (rule == CopyRule::Owner)
      for (uint32_t i : index.non_canonical(k, ch.id)) mask[i] = 0;
    else if (k == ElementKind::Halfedge)
      for (uint32_t i : index.border_halfedges[ch.id]) mask[i] = 0;
    out.bits().from_mask(ch.id, mask.data(), mask.size());
  };
  if (parallel) {
    mesh.for_each_chunk(body, progress);
  } else {
    const uint32_t n = static_cast<uint32_t>(mesh.n_chunks());
    for (uint32_t c = 0; c < n; ++c) {
      auto pin = mesh.pin(c);
      body(*pin);
      if (progress && !progress(double(c + 1) / n)) throw Cancelled();
    }
  }
  sync_copies(index, out, rule);
}

}  // namespace detail

void check_selection(const SeamIndex& index, const Selection& sel, const char* what) {
  if (sel.bits().chunk_sizes() != index.layout(sel.kind()))
    throw InvalidArgument(std::string(what) + ": this " + element_kind_name(sel.kind()) +
                          "Selection was made for another mesh, or before the mesh changed "
                          "(deletion renumbers elements): make it again");
}

uint64_t count_selected(const SeamIndex& index, const Selection& sel) {
  check_selection(index, sel, "n_selected");
  uint64_t n = sel.bits().count();
  const ChunkedBitset& b = sel.bits();
  const ElementKind k = sel.kind();
  if (k == ElementKind::Face) return n;
  for (uint32_t c = 0; c < index.n_chunks(); ++c) {
    if (b.state(c) == ChunkState::AllClear) continue;
    for (uint32_t i : index.non_canonical(k, c)) n -= b.test(c, i);
  }
  return n;
}

std::vector<Handle> selected_handles(const SeamIndex& index, const Selection& sel) {
  check_selection(index, sel, "selected");
  std::vector<Handle> out;
  out.reserve(count_selected(index, sel));
  const ElementKind k = sel.kind();
  for (uint32_t c = 0; c < index.n_chunks(); ++c) {
    const auto& skip = index.non_canonical(k, c);
    size_t s = 0;
    sel.bits().for_each_set(c, [&](uint64_t i) {
      while (s < skip.size() && skip[s] < i) ++s;
      if (s < skip.size() && skip[s] == i) return;
      out.emplace_back(c, static_cast<uint32_t>(i));
    });
  }
  return out;
}

void sync_copies(const SeamIndex& index, Selection& sel, CopyRule rule) {
  ChunkedBitset& b = sel.bits();
  switch (sel.kind()) {
    case ElementKind::Vertex:
      for (size_t g = 0; g < index.n_vertex_groups(); ++g) {
        const auto* m = &index.vertex_members[index.vertex_offsets[g]];
        const size_t n = index.vertex_offsets[g + 1] - index.vertex_offsets[g];
        bool v = b.test(m[0].chunk, m[0].local);
        if (rule == CopyRule::Any)
          for (size_t i = 1; i < n && !v; ++i) v = b.test(m[i].chunk, m[i].local);
        for (size_t i = 0; i < n; ++i) b.set(m[i].chunk, m[i].local, v);
      }
      break;
    case ElementKind::Edge:
      for (auto& [x, y] : index.edge_pairs) {
        bool v = b.test(x.chunk, x.local);
        if (rule == CopyRule::Any) v = v || b.test(y.chunk, y.local);
        b.set(x.chunk, x.local, v);
        b.set(y.chunk, y.local, v);
      }
      break;
    case ElementKind::Halfedge:
      for (uint32_t c = 0; c < index.n_chunks(); ++c)
        if (b.state(c) != ChunkState::AllClear)
          for (uint32_t h : index.border_halfedges[c]) b.set(c, h, false);
      break;
    case ElementKind::Face:
      break;
  }
}

void set_selected(const SeamIndex& index, Selection& sel, Handle h, bool value) {
  check_selection(index, sel, "select");
  ChunkedBitset& b = sel.bits();
  if (!h.is_valid() || h.chunk() >= index.n_chunks() ||
      h.idx() >= index.layout(sel.kind())[h.chunk()])
    throw InvalidArgument(std::string(element_kind_name(sel.kind())) + " " +
                          std::to_string(h.chunk()) + ":" + std::to_string(h.idx()) +
                          " is not an element of this mesh");
  const uint32_t c = h.chunk(), i = h.idx();
  auto find = [](const std::vector<std::pair<uint32_t, uint32_t>>& v, uint32_t x) -> int64_t {
    auto it = std::lower_bound(v.begin(), v.end(), std::make_pair(x, 0u));
    return (it != v.end() && it->first == x) ? int64_t(it->second) : -1;
  };
  switch (sel.kind()) {
    case ElementKind::Vertex: {
      const int64_t g = find(index.vertex_group_of[c], i);
      if (g < 0) {
        b.set(c, i, value);
      } else {
        for (uint64_t k = index.vertex_offsets[g]; k < index.vertex_offsets[g + 1]; ++k)
          b.set(index.vertex_members[k].chunk, index.vertex_members[k].local, value);
      }
      break;
    }
    case ElementKind::Edge: {
      const int64_t p = find(index.edge_pair_of[c], i);
      if (p < 0) {
        b.set(c, i, value);
      } else {
        b.set(index.edge_pairs[p].first.chunk, index.edge_pairs[p].first.local, value);
        b.set(index.edge_pairs[p].second.chunk, index.edge_pairs[p].second.local, value);
      }
      break;
    }
    case ElementKind::Halfedge: {
      const auto& borders = index.border_halfedges[c];
      auto it = std::lower_bound(borders.begin(), borders.end(), i);
      if (it != borders.end() && *it == i) {
        throw InvalidArgument("halfedge " + std::to_string(c) + ":" + std::to_string(i) +
                              " is a chunk border halfedge; select its twin (the mesh's "
                              "opposite_halfedge) instead");
      }
      b.set(c, i, value);
      break;
    }
    case ElementKind::Face:
      b.set(c, i, value);
      break;
  }
}

void invert_selection(const SeamIndex& index, Selection& sel) {
  check_selection(index, sel, "invert");
  sel.invert();
  if (sel.kind() == ElementKind::Halfedge) sync_copies(index, sel, CopyRule::Owner);
}

std::vector<uint8_t> selection_to_bytes(const Selection& sel) {
  std::vector<uint8_t> out = {'M', 'P', 'S', 'L', static_cast<uint8_t>(sel.kind())};
  const std::vector<uint8_t> b = sel.bits().serialize();
  out.insert(out.end(), b.begin(), b.end());
  return out;
}

Selection selection_from_bytes(const std::vector<uint8_t>& bytes, const std::string& source) {
  if (bytes.size() < 5 || std::memcmp(bytes.data(), "MPSL", 4) != 0)
    throw FormatError(source, "byte 0", "not a MeshPipe selection file (no MPSL header)");
  if (bytes[4] > 3)
    throw FormatError(source, "byte 4", "unknown element kind " + std::to_string(bytes[4]));
  return Selection(static_cast<ElementKind>(bytes[4]),
                   ChunkedBitset::parse(bytes.data() + 5, bytes.size() - 5, source));
}

Selection empty_selection(const SeamIndex& index, ElementKind kind) {
  return Selection(kind, index.layout(kind));
}

Selection select_all(const SeamIndex& index, ElementKind kind) {
  Selection s(kind, index.layout(kind));
  s.select_all(true);
  if (kind == ElementKind::Halfedge) sync_copies(index, s, CopyRule::Owner);
  return s;
}

Selection select_boundary(const ChunkedMesh& mesh, ElementKind kind, const ProgressFn& progress) {
  auto ix = mesh.seam_index();
  Selection out = empty_selection(*ix, kind);
  detail::fill_selection(
      mesh, *ix, out,
      [&](const Chunk& ch, std::vector<uint8_t>& mask) {
        const HalfedgeMesh& m = ch.mesh;
        const auto& borders = ix->border_halfedges[ch.id];
        auto true_boundary = [&](Halfedge h) {
          return m.is_boundary(h) && !std::binary_search(borders.begin(), borders.end(), h.idx());
        };
        switch (kind) {
          case ElementKind::Vertex:
            for (Vertex v : m.vertices())
              if (m.is_isolated(v)) mask[v.idx()] = 1;
            for (Halfedge h : m.halfedges())
              if (true_boundary(h)) mask[m.from_vertex(h).idx()] = mask[m.to_vertex(h).idx()] = 1;
            break;
          case ElementKind::Halfedge:
            for (Halfedge h : m.halfedges())
              if (true_boundary(h)) mask[h.idx()] = 1;
            break;
          case ElementKind::Edge:
            for (Halfedge h : m.halfedges())
              if (true_boundary(h)) mask[h.idx() >> 1] = 1;
            break;
          case ElementKind::Face:
            for (Halfedge h : m.halfedges())
              if (true_boundary(h)) {
                const Face f = m.face(m.opposite_halfedge(h));
                if (f.is_valid()) mask[f.idx()] = 1;
              }
            break;
        }
      },
      true, kind == ElementKind::Vertex ? CopyRule::Any : CopyRule::Owner, progress);
  return out;
}

Selection select_by_expr(const ChunkedMesh& mesh, ElementKind kind,
                         const std::function<bool(Handle)>& fn, const ProgressFn& progress) {
  auto ix = mesh.seam_index();
  Selection out = empty_selection(*ix, kind);
  detail::fill_selection(
      mesh, *ix, out,
      [&](const Chunk& ch, std::vector<uint8_t>& mask) {
        const auto& skip = ix->non_canonical(kind, ch.id);
        size_t s = 0;
        detail::for_each_live(ch.mesh, kind, [&](uint32_t i) {
          while (s < skip.size() && skip[s] < i) ++s;
          if (s < skip.size() && skip[s] == i) return;
          mask[i] = fn(Handle(ch.id, i)) ? 1 : 0;
        });
      },
      false, CopyRule::Owner, progress);
  return out;
}

Selection select_where(const ChunkedMesh& mesh, ElementKind kind, const ChunkPredicate& fn,
                       bool parallel, const ProgressFn& progress) {
  auto ix = mesh.seam_index();
  Selection out = empty_selection(*ix, kind);
  detail::fill_selection(
      mesh, *ix, out, [&](const Chunk& ch, std::vector<uint8_t>& mask) { fn(ch, mask.data()); },
      parallel, CopyRule::Owner, progress);
  return out;
}

Selection select_inside(const ChunkedMesh& mesh, ElementKind kind, const Volume& volume,
                        const ProgressFn& progress) {
  auto ix = mesh.seam_index();
  Selection out = empty_selection(*ix, kind);
  detail::fill_selection(
      mesh, *ix, out,
      [&](const Chunk& ch, std::vector<uint8_t>& mask) {
        const HalfedgeMesh& m = ch.mesh;
        std::vector<uint8_t> in(m.vertices_size(), 0);
        for (Vertex v : m.vertices()) in[v.idx()] = volume.contains(m.position(v));
        switch (kind) {
          case ElementKind::Vertex:
            mask.swap(in);
            break;
          case ElementKind::Halfedge:
            for (Halfedge h : m.halfedges())
              mask[h.idx()] = in[m.from_vertex(h).idx()] && in[m.to_vertex(h).idx()];
            break;
          case ElementKind::Edge:
            for (Edge e : m.edges()) {
              const Halfedge h = m.halfedge(e, 0);
              mask[e.idx()] = in[m.from_vertex(h).idx()] && in[m.to_vertex(h).idx()];
            }
            break;
          case ElementKind::Face:
            for (Face f : m.faces()) {
              bool all = true;
              for (Vertex v : m.vertices(f)) all = all && in[v.idx()];
              mask[f.idx()] = all;
            }
            break;
        }
      },
      true, CopyRule::Owner, progress);
  return out;
}

}  // namespace meshpipe
