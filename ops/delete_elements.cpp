// Deletion with garbage collection over chunks. Each chunk deletes its selected elements (the
// copies of a seam vertex or border edge carry the same bit, so every chunk deletes its copy),
// compacts itself, and reports its possibly shared vertices by global id; the seam tables are
// then matched again from those records (ooc/seam_match.h), as after an import.
#include "ops/delete_elements.h"

#include <atomic>

#include "ooc/seam_match.h"
#include "ops/select_convert.h"

namespace meshpipe {

DeleteResult delete_selected(ChunkedMesh& mesh, const Selection& input, const DeleteOptions& opt) {
  auto ix = mesh.seam_index();
  check_selection(*ix, input, "delete");
  DeleteResult res;
  res.vertices_before = mesh.n_vertices();
  res.faces_before = mesh.n_faces();
  res.edges_before = mesh.n_edges();
  const Selection sel = input.kind() == ElementKind::Halfedge
                            ? convert_selection(mesh, input, ElementKind::Edge, 1)
                            : input;
  const ElementKind k = sel.kind();
  const uint32_t L = static_cast<uint32_t>(mesh.n_chunks());
  std::vector<SeamRecords> records(L);
  std::vector<uint8_t> changed(L, 0);
  ProgressFn p1, p2;
  if (opt.progress) {
    // Once chunks start changing, the deletion runs to the end (a half-done deletion would
    // leave seam tables that disagree): pass 1 reports progress but is not cancelled.
    if (!opt.progress(0.0)) throw Cancelled();
    p1 = [&](double f) {
      opt.progress(0.6 * f);
      return true;
    };
    p2 = [&](double f) { return opt.progress(0.6 + 0.4 * f); };
  }
  // Pass 1: delete, collect, compact.
  mesh.for_each_chunk(
      [&](const Chunk& ro) {
        const uint32_t c = ro.id;
        std::vector<uint8_t> was_seam(ro.mesh.vertices_size(), 0);
        for (size_t i = 0; i < ro.seams.n_seam_vertices(); ++i)
          if (ro.seams.copy_offsets[i + 1] > ro.seams.copy_offsets[i])
            was_seam[ro.seams.vertex_local[i]] = 1;
        if (sel.bits().state(c) == ChunkState::AllClear) {
          records[c] = collect_seam_records(ro, [&](uint32_t v) { return was_seam[v] != 0; });
          return;
        }
        auto pin = mesh.pin(c);
        Chunk& ch = pin.mutable_chunk();
        HalfedgeMesh& m = ch.mesh;
        const std::vector<uint8_t> bits = sel.bits().to_mask(c);
        switch (k) {
          case ElementKind::Vertex:
            for (Vertex v : m.vertices())
              if (bits[v.idx()]) m.delete_vertex(v);
            break;
          case ElementKind::Edge:
            for (Edge e : m.edges())
              if (bits[e.idx()]) m.delete_edge(e);
            break;
          case ElementKind::Face:
            for (Face f : m.faces())
              if (bits[f.idx()]) m.delete_face(f);
            break;
          case ElementKind::Halfedge:
            break;  // converted to edges above
        }
        if (m.has_garbage()) {
          // Surviving vertices keep their relative order: compact the per-vertex arrays alike.
          std::vector<uint64_t> ids;
          std::vector<uint8_t> seam;
          ids.reserve(m.n_vertices());
          for (Vertex v : m.vertices()) {
            ids.push_back(ch.global_ids[v.idx()]);
            seam.push_back(was_seam[v.idx()]);
          }
          m.garbage_collection();
          ch.global_ids.swap(ids);
          was_seam.swap(seam);
          changed[c] = 1;
        }
        ch.seams = SeamTable{};  // stale until pass 2; the records below stand for it
        records[c] = collect_seam_records(ch, [&](uint32_t v) { return was_seam[v] != 0; });
      },
      p1);
  SeamMatchStats st;
  std::vector<SeamTable> seams = match_seams(records, &st);
  // Pass 2: attach the new tables where they changed; count.
  std::atomic<uint64_t> nv{0}, nf{0}, ne{0}, nb{0}, nchanged{0};
  mesh.for_each_chunk(
      [&](const Chunk& ro) {
        const uint32_t c = ro.id;
        const Chunk* ch = &ro;
        ChunkedMesh::Pin pin;
        if (changed[c] || !(ro.seams == seams[c])) {
          pin = mesh.pin(c);
          Chunk& w = pin.mutable_chunk();
          w.seams = std::move(seams[c]);
          ch = &w;
          ++nchanged;
        }
        const HalfedgeMesh& m = ch->mesh;
        uint64_t v = 0, e = 0, b = 0;
        for (Vertex x : m.vertices()) v += ch->owns(x);
        for (Edge x : m.edges()) {
          const uint32_t h0 = x.idx() << 1;
          int64_t bb = ch->seams.find_border(h0);
          if (bb < 0) bb = ch->seams.find_border(h0 | 1u);
          if (bb >= 0) {
            e += ch->seams.twin_chunk[bb] > c;
          } else {
            ++e;
            b += m.is_boundary(x);
          }
        }
        nv += v;
        ne += e;
        nb += b;
        nf += m.n_faces();
      },
      p2);
  mesh.connectivity_changed();
  mesh.set_counts(nv, nf, ne, nb, st.seam_vertices);
  res.vertices = nv;
  res.faces = nf;
  res.edges = ne;
  res.boundary_edges = nb;
  res.chunks_changed = nchanged;
  return res;
}

}  // namespace meshpipe
