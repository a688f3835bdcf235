// Import pass 6: the chunks written with their seam tables; the manifest filled.
#include "ooc/import/import_run.h"

namespace meshpipe {
namespace import_detail {

void Import::write_chunks() {
  const ReadFd sfile(spill->path()), tfile(tables->path());
  Manifest& man = store->staged();
  man.chunks.resize(L);
  for (uint32_t c = 0; c < L; ++c) man.chunks[c].id = c;
  done = 0;
  std::atomic<uint64_t> sum_edges{0}, sum_boundary{0}, owned_v{0}, faces{0};
  std::mutex minmax;
  rep.min_chunk_faces = ~uint64_t(0);
  arena->execute([&] {
    tbb::parallel_for(uint32_t(0), L, [&](uint32_t c) {
      if (cancel) return;
      std::unique_ptr<Chunk> chunk;
      if (kept[c]) {
        chunk = std::move(kept[c]);
      } else {
        std::vector<uint8_t> bytes(spill_at[c].second);
        sfile.read(spill_at[c].first, bytes.size(), bytes.data());
        chunk = std::make_unique<Chunk>(decode_chunk(std::move(bytes), sfile.path(), c));
      }
      {
        std::vector<SeamTable> parts;
        std::vector<char> blob;
        for (auto [at, n] : tables_at[c]) {
          blob.resize(n);
          tfile.read(at, n, blob.data());
          parts.push_back(get_seam_table(blob, tfile.path(), at, c));
        }
        chunk->seams = merge_seam_tables(parts);
      }
      ChunkInfo info = store->write_chunk(*chunk);
      uint64_t own = 0;
      for (Vertex v : chunk->mesh.vertices()) own += chunk->owns(v);
      owned_v += own;
      faces += chunk->mesh.n_faces();
      sum_edges += summaries[c].edges;
      sum_boundary += summaries[c].boundary_edges;
      {
        std::lock_guard<std::mutex> lock(minmax);
        rep.min_chunk_faces = std::min<uint64_t>(rep.min_chunk_faces, chunk->mesh.n_faces());
        rep.max_chunk_faces = std::max<uint64_t>(rep.max_chunk_faces, chunk->mesh.n_faces());
        rep.bytes_on_disk += info.file_bytes;
        rep.raw_bytes += info.raw_bytes;
      }
      tick(0.75, 0.24);
    });
  });
  if (cancel) throw Cancelled();

  for (auto& s : summaries) {
    rep.degenerate_faces += s.build.degenerate_faces;  // none left after routing
    rep.nonmanifold_edges += s.build.nonmanifold_edges;
    rep.split_vertices += s.build.split_vertices;
  }
  rep.chunks = L;
  rep.vertices = owned_v;
  rep.faces = faces;
  rep.seam_vertices = distinct_seam;
  rep.border_edges = matched;
  rep.edges = sum_edges - matched;
  rep.boundary_edges = sum_boundary - 2 * matched;
  if (L == 0) rep.min_chunk_faces = 0;

  man.precision = header.precision;
  man.bbox = spool->bbox;
  man.vertices = rep.vertices;
  man.faces = rep.faces;
  man.edges = rep.edges;
  man.boundary_edges = rep.boundary_edges;
  man.seam_vertices = rep.seam_vertices;
  man.source = header.metadata;
  man.partition = tree.nodes;
  man.import_report = {{"input_vertices", nv},
                       {"input_faces", nf},
                       {"degenerate_faces", rep.degenerate_faces},
                       {"nonmanifold_edges", rep.nonmanifold_edges},
                       {"split_vertices", rep.split_vertices},
                       {"unmatched_borders", rep.unmatched_borders},
                       {"skipped_faces", rep.read.skipped_faces},
                       {"skipped_vertices", rep.read.skipped_vertices}};
  if (L > 0) {
    Chunk first = store->read_chunk(0);
    auto add = [&](ElementKind k, const std::vector<std::string>& names,
                   const PropertyContainer& pc) {
      for (auto& n : names) man.properties.push_back({k, n, pc.find(n)->type()});
    };
    const HalfedgeMesh& m = first.mesh;
    add(ElementKind::Vertex, m.vertex_properties(), m.vertex_property_container());
    add(ElementKind::Halfedge, m.halfedge_properties(), m.halfedge_property_container());
    add(ElementKind::Edge, m.edge_properties(), m.edge_property_container());
    add(ElementKind::Face, m.face_properties(), m.face_property_container());
  }
}

}  // namespace import_detail
}  // namespace meshpipe
