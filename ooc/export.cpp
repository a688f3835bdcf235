#include "ooc/export.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <unordered_map>

#include "core/mesh_builder.h"
#include "ooc/chunk_cache.h"
#include "ooc/store.h"

namespace meshpipe {

ExportReport export_store(const std::string& store_path, const std::string& out,
                          const ExportOptions& opt) {
  const auto t0 = std::chrono::steady_clock::now();
  Store store = Store::open(store_path);
  ChunkCache cache(store, opt.memory_budget);
  const Manifest& man = store.manifest();
  const uint32_t n = static_cast<uint32_t>(man.chunks.size());
  ExportReport rep;
  try {
    auto writer = make_writer(out, opt.write);
    StreamHeader h;
    h.source = store_path;
    h.vertex_count = man.vertices;
    h.face_count = man.faces;
    h.precision = man.precision;
    h.metadata = man.source;
    EmitLayout layout;
    if (n > 0) {
      auto p = cache.pin(0);
      layout = emit_layout(p->mesh);
    }
    h.metadata.vertex_attributes = layout.vertex;
    h.metadata.face_attributes = layout.face;
    h.metadata.corner_attributes = layout.corner;
    writer->begin(h);
    auto progress = [&](double f) {
      if (opt.progress && !opt.progress(f)) throw Cancelled();
    };

    // Pass 1: owned vertices, chunk by chunk; remember the output index of seam vertices and
    // the first output index of each chunk.
    std::unordered_map<uint64_t, uint64_t> seam_out;
    std::vector<uint64_t> chunk_base(n + 1, 0);
    uint64_t next = 0;
    VertexBatch vb;
    for (uint32_t c = 0; c < n; ++c) {
      auto p = cache.pin(c);
      const HalfedgeMesh& m = p->mesh;
      chunk_base[c] = next;
      std::vector<uint32_t> ids;
      for (Vertex v : m.vertices())
        if (p->owns(v)) ids.push_back(v.idx());
      std::vector<double> pos(3 * ids.size());
      for (size_t i = 0; i < ids.size(); ++i) {
        const Vec3& x = m.position(m.vertex_handle(ids[i]));
        pos[3 * i] = x[0], pos[3 * i + 1] = x[1], pos[3 * i + 2] = x[2];
      }
      std::vector<std::vector<double>> attrs(layout.vertex.size());
      vb.attributes.clear();
      for (size_t a = 0; a < attrs.size(); ++a) {
        attrs[a].resize(layout.vertex[a].components * ids.size());
        load_attribute(m.vertex_property_container(), layout.vertex[a], ids.data(), ids.size(),
                       attrs[a].data());
        vb.attributes.push_back(attrs[a].data());
      }
      for (size_t i = 0; i < p->seams.n_seam_vertices(); ++i)
        if (p->seams.vertex_owner[i] == c) {
          const uint32_t l = p->seams.vertex_local[i];
          const uint64_t rank = std::lower_bound(ids.begin(), ids.end(), l) - ids.begin();
          seam_out[p->seams.vertex_global[i]] = next + rank;
        }
      vb.first = next;
      vb.count = ids.size();
      vb.positions = pos.data();
      if (vb.count) writer->vertices(vb);
      next += ids.size();
      progress(0.5 * (c + 1) / n);
    }
    chunk_base[n] = next;
    rep.vertices = next;

    // Pass 2: faces, with seam copies mapped to their owner's output index.
    uint64_t face_first = 0;
    for (uint32_t c = 0; c < n; ++c) {
      auto p = cache.pin(c);
      const HalfedgeMesh& m = p->mesh;
      // Output index of each owned local vertex: chunk base + rank among owned vertices.
      std::vector<uint64_t> local_out(m.vertices_size(), ~uint64_t(0));
      uint64_t k = chunk_base[c];
      for (Vertex v : m.vertices())
        if (p->owns(v)) local_out[v.idx()] = k++;
      for (size_t i = 0; i < p->seams.n_seam_vertices(); ++i)
        if (p->seams.vertex_owner[i] != c) {
          auto it = seam_out.find(p->seams.vertex_global[i]);
          if (it == seam_out.end())
            throw CorruptError(
                store_path, c, "seams",
                "seam vertex " + std::to_string(p->seams.vertex_global[i]) + " has no owner copy");
          local_out[p->seams.vertex_local[i]] = it->second;
        }
      FaceBatch fb;
      std::vector<uint64_t> offsets{0}, idx;
      std::vector<uint32_t> fids, hids;
      for (Face f : m.faces()) {
        for (Halfedge he : m.halfedges(f)) {
          idx.push_back(local_out[m.to_vertex(he).idx()]);
          hids.push_back(he.idx());
        }
        offsets.push_back(idx.size());
        fids.push_back(f.idx());
      }
      std::vector<std::vector<double>> fa(layout.face.size()), ca(layout.corner.size());
      for (size_t a = 0; a < fa.size(); ++a) {
        fa[a].resize(layout.face[a].components * fids.size());
        load_attribute(m.face_property_container(), layout.face[a], fids.data(), fids.size(),
                       fa[a].data());
        fb.attributes.push_back(fa[a].data());
      }
      for (size_t a = 0; a < ca.size(); ++a) {
        ca[a].resize(layout.corner[a].components * hids.size());
        load_attribute(m.halfedge_property_container(), layout.corner[a], hids.data(), hids.size(),
                       ca[a].data());
        fb.corner_attributes.push_back(ca[a].data());
      }
      fb.first = face_first;
      fb.count = fids.size();
      fb.offsets = offsets.data();
      fb.indices = idx.data();
      if (fb.count) writer->faces(fb);
      face_first += fb.count;
      progress(0.5 + 0.5 * (c + 1) / n);
    }
    rep.faces = face_first;
    ReadStats s;
    s.vertices = rep.vertices;
    s.faces = rep.faces;
    writer->end(s);
  } catch (...) {
    std::error_code ec;
    std::filesystem::remove(out, ec);
    throw;
  }
  rep.cache = cache.stats();
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return rep;
}

}  // namespace meshpipe
