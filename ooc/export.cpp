// Streaming export of a store. Memory is charged to the one budget: the seam weld map (16
// bytes per distinct seam vertex, sorted, looked up by binary search), the per-chunk batch
// buffers (sized for the largest chunk, reused from chunk to chunk), and the chunk cache, which
// gets what is left. The chunks are read twice in order (vertices, then faces): a cache that
// holds the whole store serves the second pass from memory; one that does not would only churn
// (an LRU scanned in order never hits), so it is then kept to a couple of chunks.
#include "ooc/export.h"

#include <algorithm>
#include <chrono>
#include <filesystem>

#include "core/memory.h"
#include "core/mesh_builder.h"
#include "ooc/chunk_cache.h"
#include "ooc/store/store.h"

namespace meshpipe {

namespace {

int total_components(const std::vector<AttributeSpec>& specs) {
  int n = 0;
  for (const auto& s : specs) n += s.components;
  return n;
}

}  // namespace

ExportReport export_store(const std::string& store_path, const std::string& out,
                          const ExportOptions& opt) {
  const auto t0 = std::chrono::steady_clock::now();
  Store store = Store::open(store_path);
  const Manifest& man = store.manifest();
  const uint32_t n = static_cast<uint32_t>(man.chunks.size());
  const uint64_t budget = opt.memory_budget ? opt.memory_budget : default_memory_budget();

  // Layout of the output, and decoded bytes per raw section byte, from the first chunk.
  EmitLayout layout;
  double decoded_per_raw = 1.5;
  if (n > 0) {
    Chunk first = store.read_chunk(0);
    layout = emit_layout(first.mesh);
    if (man.chunks[0].raw_bytes > 0)
      decoded_per_raw = double(first.memory_bytes()) / double(man.chunks[0].raw_bytes);
  }
  const int vcomp = total_components(layout.vertex), fcomp = total_components(layout.face),
            ccomp = total_components(layout.corner);

  // What the export holds besides the cache.
  uint64_t buffers = 0, largest = 0, store_bytes = 0;
  for (const ChunkInfo& c : man.chunks) {
    const uint64_t corners = 2 * c.edges;  // at most one per halfedge
    const uint64_t pass1 = c.vertices * (4 + 24 + 8 * uint64_t(vcomp));
    const uint64_t pass2 = c.vertices * 8 + c.faces * (8 + 4 + 8 * uint64_t(fcomp)) +
                           corners * (8 + 4 + 8 * uint64_t(ccomp));
    buffers = std::max(buffers, std::max(pass1, pass2));
    // Decoded size with a margin for allocation slack and chunks unlike the first.
    const uint64_t decoded = static_cast<uint64_t>(double(c.raw_bytes) * decoded_per_raw * 1.25);
    largest = std::max(largest, decoded);
    store_bytes += decoded;
  }
  const uint64_t weld_bytes = man.seam_vertices * sizeof(std::pair<uint64_t, uint64_t>);
  const uint64_t fixed = weld_bytes + buffers + 8 * (uint64_t(n) + 1);
  const uint64_t room = budget > fixed ? budget - fixed : 0;
  // The cache is never given less than the largest chunk: a chunk larger than the cache is
  // still loaded (once nothing else is resident), so asking for less saves nothing.
  const uint64_t cache_budget =
      store_bytes <= room ? room : std::max<uint64_t>(std::min(room, 2 * largest), largest);
  ChunkCache cache(store, std::max<uint64_t>(1, cache_budget));
  ExportReport rep;
  try {
    auto writer = make_writer(out, opt.write);
    StreamHeader h;
    h.source = store_path;
    h.vertex_count = man.vertices;
    h.face_count = man.faces;
    h.precision = man.precision;
    h.metadata = man.source;
    h.metadata.vertex_attributes = layout.vertex;
    h.metadata.face_attributes = layout.face;
    h.metadata.corner_attributes = layout.corner;
    writer->begin(h);
    auto progress = [&](double f) {
      if (opt.progress && !opt.progress(f)) throw Cancelled();
    };

    // Pass 1: owned vertices, chunk by chunk; remember the output index of seam vertices (by
    // global id, from their owner) and the first output index of each chunk.
    std::vector<std::pair<uint64_t, uint64_t>> weld;  // (global id, output index)
    weld.reserve(man.seam_vertices);
    std::vector<uint64_t> chunk_base(n + 1, 0);
    uint64_t next = 0;
    VertexBatch vb;
    std::vector<uint32_t> ids;
    std::vector<double> pos;
    std::vector<std::vector<double>> attrs(layout.vertex.size());
    for (uint32_t c = 0; c < n; ++c) {
      auto p = cache.pin(c);
      const HalfedgeMesh& m = p->mesh;
      chunk_base[c] = next;
      ids.clear();
      for (Vertex v : m.vertices())
        if (p->owns(v)) ids.push_back(v.idx());
      pos.resize(3 * ids.size());
      for (size_t i = 0; i < ids.size(); ++i) {
        const Vec3& x = m.position(m.vertex_handle(ids[i]));
        pos[3 * i] = x[0], pos[3 * i + 1] = x[1], pos[3 * i + 2] = x[2];
      }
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
          weld.emplace_back(p->seams.vertex_global[i], next + rank);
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
    std::sort(weld.begin(), weld.end());
    std::vector<uint32_t>().swap(ids);
    std::vector<double>().swap(pos);
    std::vector<std::vector<double>>().swap(attrs);
    release_free_memory();

    // Pass 2: faces, with seam copies mapped to their owner's output index.
    uint64_t face_first = 0;
    std::vector<uint64_t> local_out, offsets, idx;
    std::vector<uint32_t> fids, hids;
    std::vector<std::vector<double>> fa(layout.face.size()), ca(layout.corner.size());
    for (uint32_t c = 0; c < n; ++c) {
      auto p = cache.pin(c);
      const HalfedgeMesh& m = p->mesh;
      // Output index of each owned local vertex: chunk base + rank among owned vertices.
      local_out.assign(m.vertices_size(), ~uint64_t(0));
      uint64_t k = chunk_base[c];
      for (Vertex v : m.vertices())
        if (p->owns(v)) local_out[v.idx()] = k++;
      for (size_t i = 0; i < p->seams.n_seam_vertices(); ++i)
        if (p->seams.vertex_owner[i] != c) {
          const uint64_t g = p->seams.vertex_global[i];
          auto it = std::lower_bound(weld.begin(), weld.end(), std::make_pair(g, uint64_t(0)));
          if (it == weld.end() || it->first != g)
            throw CorruptError(store_path, c, "seams",
                               "seam vertex " + std::to_string(g) + " has no owner copy");
          local_out[p->seams.vertex_local[i]] = it->second;
        }
      FaceBatch fb;
      offsets.assign(1, 0);
      idx.clear(), fids.clear(), hids.clear();
      for (Face f : m.faces()) {
        for (Halfedge he : m.halfedges(f)) {
          idx.push_back(local_out[m.to_vertex(he).idx()]);
          hids.push_back(he.idx());
        }
        offsets.push_back(idx.size());
        fids.push_back(f.idx());
      }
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
