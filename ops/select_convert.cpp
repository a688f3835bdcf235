// Selection conversions and grow/shrink, after the MeshPipe prototype's Listings 3 and 7
// ("MeshPipe: a Python-based tool for easy automation and demonstration of geometry
// processing pipelines"). Each chunk is converted on its own from its bits; the few facts
// that live across a seam (the twin of a border halfedge, the face on the other side of a
// border edge) come from the SeamIndex and the selection's bits of the neighbour chunk.
#include "ops/select_convert.h"

#include <algorithm>

namespace meshpipe {

namespace {

/// Index of local halfedge h among the chunk's border halfedges, or -1.
int64_t border_of(const SeamIndex& ix, uint32_t c, uint32_t h) {
  const auto& b = ix.border_halfedges[c];
  auto it = std::lower_bound(b.begin(), b.end(), h);
  return (it != b.end() && *it == h) ? it - b.begin() : -1;
}

}  // namespace

Selection convert_selection(const ChunkedMesh& mesh, const Selection& sel, ElementKind to,
                            unsigned min_count, const ProgressFn& progress) {
  auto ixp = mesh.seam_index();
  const SeamIndex& ix = *ixp;
  check_selection(ix, sel, "convert");
  const ElementKind from = sel.kind();
  if (from == to) return sel;
  const unsigned need = std::max(1u, min_count);
  Selection out = empty_selection(ix, to);
  const ChunkedBitset& in = sel.bits();
  const CopyRule rule = to == ElementKind::Vertex ? CopyRule::Any : CopyRule::Owner;
  detail::fill_selection(
      mesh, ix, out,
      [&](const Chunk& ch, std::vector<uint8_t>& mask) {
        const HalfedgeMesh& m = ch.mesh;
        const uint32_t c = ch.id;
        const std::vector<uint8_t> bits = in.to_mask(c);
        // Bit of halfedge h in the input, looking across the seam for border halfedges.
        auto hbit = [&](Halfedge h) -> unsigned {
          const int64_t b = border_of(ix, c, h.idx());
          if (b < 0) return bits[h.idx()];
          // the twin face halfedge runs the same direction in the neighbour chunk
          const SeamTable& s = ch.seams;
          const int64_t sb = s.find_border(h.idx());
          return in.test(s.twin_chunk[sb], s.twin_halfedge[sb]);
        };
        // Input bit of the face on each side of an edge (0 where there is none).
        auto fbit = [&](Halfedge h) -> unsigned {
          const Face f = m.face(h);
          if (f.is_valid()) return bits[f.idx()];
          const int64_t b = border_of(ix, c, h.idx());
          if (b < 0) return 0;
          const auto& bf = ix.border_faces[c][b];
          return in.test(bf.twin_chunk, bf.twin_face);
        };
        switch (to) {
          case ElementKind::Vertex: {
            auto mark = [&](Halfedge h) {
              mask[m.from_vertex(h).idx()] = mask[m.to_vertex(h).idx()] = 1;
            };
            if (from == ElementKind::Halfedge) {
              for (Halfedge h : m.halfedges())
                if (bits[h.idx()]) mark(h);
            } else if (from == ElementKind::Edge) {
              for (Edge e : m.edges())
                if (bits[e.idx()]) mark(m.halfedge(e, 0));
            } else {
              for (Face f : m.faces())
                if (bits[f.idx()])
                  for (Vertex v : m.vertices(f)) mask[v.idx()] = 1;
            }
            break;
          }
          case ElementKind::Halfedge:
            for (Halfedge h : m.halfedges()) {
              unsigned n = 0;
              if (from == ElementKind::Vertex) {
                n = bits[m.from_vertex(h).idx()] + bits[m.to_vertex(h).idx()];
              } else if (from == ElementKind::Edge) {
                n = bits[h.idx() >> 1] ? need : 0;
              } else {  // face: its own halfedges
                const Face f = m.face(h);
                n = (f.is_valid() && bits[f.idx()]) ? need : 0;
              }
              mask[h.idx()] = n >= need;
            }
            break;
          case ElementKind::Edge:
            for (Edge e : m.edges()) {
              const Halfedge h0 = m.halfedge(e, 0), h1 = m.halfedge(e, 1);
              unsigned n = 0;
              if (from == ElementKind::Vertex)
                n = bits[m.from_vertex(h0).idx()] + bits[m.to_vertex(h0).idx()];
              else if (from == ElementKind::Halfedge)
                n = hbit(h0) + hbit(h1);
              else
                n = fbit(h0) + fbit(h1);
              mask[e.idx()] = n >= need;
            }
            break;
          case ElementKind::Face:
            for (Face f : m.faces()) {
              unsigned n = 0;
              for (Halfedge h : m.halfedges(f)) {
                if (from == ElementKind::Vertex)
                  n += bits[m.to_vertex(h).idx()];
                else if (from == ElementKind::Halfedge)
                  n += bits[h.idx()];
                else
                  n += bits[h.idx() >> 1];
              }
              mask[f.idx()] = n >= need;
            }
            break;
        }
      },
      true, rule, progress);
  return out;
}

void grow_selection(const ChunkedMesh& mesh, Selection& sel, unsigned steps,
                    const ProgressFn& progress) {
  check_selection(*mesh.seam_index(), sel, "grow");
  for (unsigned s = 0; s < steps; ++s) {
    ProgressFn p;
    if (progress) p = [&](double f) { return progress((s + f) / steps); };
    const Selection before = sel;
    if (sel.kind() == ElementKind::Vertex) {
      // neighbours along edges: vertex -> edge (any endpoint) -> vertex
      Selection e = convert_selection(mesh, sel, ElementKind::Edge, 1, p);
      sel.combine(convert_selection(mesh, e, ElementKind::Vertex, 1, p));
    } else {
      Selection v = convert_selection(mesh, sel, ElementKind::Vertex, 1, p);
      sel.combine(convert_selection(mesh, v, sel.kind(), 1, p));
    }
    if (sel == before) break;  // the fixpoint: every further step would do the same
  }
  if (progress) progress(1.0);
}

void shrink_selection(const ChunkedMesh& mesh, Selection& sel, unsigned steps,
                      const ProgressFn& progress) {
  auto ix = mesh.seam_index();
  check_selection(*ix, sel, "shrink");
  invert_selection(*ix, sel);
  grow_selection(mesh, sel, steps, progress);
  invert_selection(*ix, sel);
}

}  // namespace meshpipe
