// Import pass 4: each leaf built into a chunk, its seam records written out.
#include "ooc/import/import_run.h"

namespace meshpipe {
namespace import_detail {

std::unique_ptr<Chunk> Import::build_leaf(uint32_t c, LeafScratch& s, LeafSummary& summary,
                                          SeamRecords& seam) {
  buckets->read(c, *bfile, s.data);
  s.offsets.assign(1, 0);
  s.gidx.clear(), s.isolated.clear(), s.fattr.clear(), s.cattr.clear();
  size_t at = 0;
  while (at < s.data.size()) {
    uint32_t arity;
    std::memcpy(&arity, s.data.data() + at, 4);
    at += 4;
    if (arity == 0) {
      uint64_t v;
      std::memcpy(&v, s.data.data() + at, 8);
      at += 8;
      s.isolated.push_back(v);
      continue;
    }
    const size_t base = s.gidx.size();
    s.gidx.resize(base + arity);
    if (ib == 8) {
      std::memcpy(s.gidx.data() + base, s.data.data() + at, arity * 8);
    } else {
      for (uint32_t k = 0; k < arity; ++k) {
        uint32_t v;
        std::memcpy(&v, s.data.data() + at + 4 * k, 4);
        s.gidx[base + k] = v;
      }
    }
    at += arity * ib;
    s.offsets.push_back(s.gidx.size());
    const size_t fb = s.fattr.size(), cb = s.cattr.size();
    s.fattr.resize(fb + fcomp);
    if (fcomp) std::memcpy(s.fattr.data() + fb, s.data.data() + at, fcomp * 8);
    at += fcomp * 8;
    s.cattr.resize(cb + ccomp * arity);
    if (ccomp) std::memcpy(s.cattr.data() + cb, s.data.data() + at, ccomp * arity * 8);
    at += ccomp * arity * 8;
  }
  // Distinct vertex ids in ascending order, and each corner's local index. Ids of a chunk
  // are usually close together: then a dense table over their range replaces sorting.
  std::vector<uint64_t>& ids = s.ids;
  ids.clear();
  s.lidx.resize(s.gidx.size());
  uint64_t lo = ~uint64_t(0), hi = 0;
  for (uint64_t g : s.gidx) lo = std::min(lo, g), hi = std::max(hi, g);
  for (uint64_t g : s.isolated) lo = std::min(lo, g), hi = std::max(hi, g);
  const size_t n_refs = s.gidx.size() + s.isolated.size();
  if (n_refs > 0 && hi - lo < 16 * uint64_t(n_refs) + 1024) {
    s.dense.assign(hi - lo + 1, 0);
    for (uint64_t g : s.gidx) s.dense[g - lo] = 1;
    for (uint64_t g : s.isolated) s.dense[g - lo] = 1;
    for (uint64_t k = 0; k < s.dense.size(); ++k)
      if (s.dense[k]) {
        s.dense[k] = static_cast<uint32_t>(ids.size());
        ids.push_back(lo + k);
      }
    for (size_t i = 0; i < s.gidx.size(); ++i) s.lidx[i] = s.dense[s.gidx[i] - lo];
  } else {
    ids.assign(s.gidx.begin(), s.gidx.end());
    ids.insert(ids.end(), s.isolated.begin(), s.isolated.end());
    std::sort(ids.begin(), ids.end());
    ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
    for (size_t i = 0; i < s.gidx.size(); ++i)
      s.lidx[i] = std::lower_bound(ids.begin(), ids.end(), s.gidx[i]) - ids.begin();
  }
  s.vrec.resize(ids.size() * rec);
  gather_records(*vfile, ids, rec, s.vrec.data(), s.page);
  s.lflag.resize(ids.size());
  gather_records(*lfile, ids, 4, reinterpret_cast<char*>(s.lflag.data()), s.page);

  auto chunk = std::make_unique<Chunk>(c);
  MeshBuilder mb(chunk->mesh);
  StreamHeader h = header;
  h.vertex_count = ids.size();
  h.face_count = s.offsets.size() - 1;
  mb.begin(h);
  {
    VertexBatch vb;
    vb.count = ids.size();
    s.pos.resize(3 * ids.size());
    s.vattr.resize(header.metadata.vertex_attributes.size());
    const double* r = reinterpret_cast<const double*>(s.vrec.data());
    for (size_t i = 0; i < ids.size(); ++i)
      std::memcpy(&s.pos[3 * i], r + i * spool->record_doubles, 24);
    size_t k = 3;
    for (size_t a = 0; a < s.vattr.size(); ++a) {
      const int cc = header.metadata.vertex_attributes[a].components;
      s.vattr[a].resize(cc * ids.size());
      for (size_t i = 0; i < ids.size(); ++i)
        std::memcpy(&s.vattr[a][cc * i], r + i * spool->record_doubles + k, cc * 8);
      k += cc;
      vb.attributes.push_back(s.vattr[a].data());
    }
    vb.positions = s.pos.data();
    mb.vertices(vb);
  }
  {
    FaceBatch fb;
    fb.count = s.offsets.size() - 1;
    fb.offsets = s.offsets.data();
    fb.indices = s.lidx.data();
    size_t k = 0;
    s.fattr_split.resize(header.metadata.face_attributes.size());
    for (size_t a = 0; a < s.fattr_split.size(); ++a) {
      const int cc = header.metadata.face_attributes[a].components;
      s.fattr_split[a].resize(cc * fb.count);
      for (size_t f = 0; f < fb.count; ++f)
        std::memcpy(&s.fattr_split[a][cc * f], &s.fattr[f * fcomp + k], cc * 8);
      k += cc;
      fb.attributes.push_back(s.fattr_split[a].data());
    }
    k = 0;
    s.cattr_split.resize(header.metadata.corner_attributes.size());
    const uint64_t corners = s.offsets.back();
    for (size_t a = 0; a < s.cattr_split.size(); ++a) {
      const int cc = header.metadata.corner_attributes[a].components;
      s.cattr_split[a].resize(cc * corners);
      for (size_t f = 0; f < fb.count; ++f) {
        const uint64_t o = s.offsets[f], n = s.offsets[f + 1] - o;
        // cattr holds, per face, ccomp values per corner grouped by attribute.
        const double* src = &s.cattr[o * ccomp];
        for (uint64_t i = 0; i < n; ++i)
          std::memcpy(&s.cattr_split[a][cc * (o + i)], src + k * n + cc * i, cc * 8);
      }
      k += cc;
      fb.corner_attributes.push_back(s.cattr_split[a].data());
    }
    mb.faces(fb);
  }
  {
    std::vector<uint8_t> keep(ids.size());
    for (size_t i = 0; i < ids.size(); ++i) keep[i] = (s.lflag[i] & kMultiBit) ? 1 : 0;
    mb.set_keep_fans(std::move(keep));
  }
  mb.end(ReadStats{});
  HalfedgeMesh& m = chunk->mesh;
  chunk->global_ids.resize(m.vertices_size());
  for (uint32_t i = 0; i < m.vertices_size(); ++i)
    chunk->global_ids[i] = i < ids.size() ? ids[i] : local_global_id(c, i);
  summary.build = mb.report();
  summary.edges = m.n_edges();
  for (Edge e : m.edges()) summary.boundary_edges += m.is_boundary(e);
  seam = collect_seam_records(
      *chunk, [&](uint32_t v) { return v < ids.size() && (s.lflag[v] & kMultiBit); });
  summary.memory_bytes = chunk->memory_bytes();
  return chunk;
}

void Import::build_chunks() {
  store = std::make_unique<Store>(Store::create(partial_store));
  created_store = true;
  vfile = std::make_unique<ReadFd>(vpath);
  lfile = std::make_unique<ReadFd>(lpath);
  bfile = std::make_unique<ReadFd>(buckets->path());
  // Leaves built at once: as many as fit half the budget (at least one), each charged
  // kBuildBytesPerFace for the faces of the largest leaf.
  uint64_t max_leaf_faces = 1;
  for (uint32_t c = 0; c < L; ++c) max_leaf_faces = std::max(max_leaf_faces, buckets->faces(c));
  const uint64_t leaf_bytes = max_leaf_faces * kBuildBytesPerFace;
  conc = static_cast<int>(std::clamp<uint64_t>(budget / 2 / leaf_bytes, 1, hw));
  // Chunks built now are kept for the write pass while they fit a quarter of the budget, and
  // what the leaves being built leave of three quarters (the last quarter: buffers, and the
  // least room a match range gets); the others are spilled (encoded) to disk rather than
  // built again. Keeping more saves little: spilling costs an encoding and a decoding, a
  // fraction of a chunk's build.
  const uint64_t kept_room = budget - budget / 4, building = uint64_t(conc) * leaf_bytes;
  const uint64_t kept_limit = std::min(budget / 4, kept_room > building ? kept_room - building : 0);
  // RSS above which freed memory is handed back after a leaf: the charged working set stays
  // below it, so RSS above it is freed memory that glibc keeps. Not lower: handing memory
  // back costs page faults when the next leaf allocates it again. (What the process held
  // before the import, its code and libraries included, is not the budget's.)
  const uint64_t trim_above = rss_at_start + budget - budget / 16;
  arena = std::make_unique<tbb::task_arena>(conc);
  summaries.resize(L);
  kept.resize(L);
  spill = std::make_unique<SeqWriter>(tmp + "/spill.bin");
  records = std::make_unique<SeqWriter>(tmp + "/seam_records.bin");
  std::mutex spill_mutex, records_mutex;
  spill_at.assign(L, {0, 0});
  records_at.assign(L, {0, 0});
  // Match cost of the seam records per bin of global ids, to cut the match ranges.
  bin_width = std::max<uint64_t>(1, (nv + kMatchBins - 1) / kMatchBins);
  match_cost.assign(kMatchBins, 0);
  Pool<LeafScratch> scratch([] { return std::make_unique<LeafScratch>(); });
  arena->execute([&] {
    tbb::parallel_for(uint32_t(0), L, [&](uint32_t c) {
      if (cancel) return;
      auto s = scratch.take();
      SeamRecords seam;
      auto chunk = build_leaf(c, *s, summaries[c], seam);
      put_seam_records(seam, s->blob);
      {
        std::lock_guard<std::mutex> lock(records_mutex);
        records_at[c] = {records->bytes(), s->blob.size()};
        records->write(s->blob.data(), s->blob.size());
        auto bin = [&](uint64_t g) { return std::min<uint64_t>(g / bin_width, kMatchBins - 1); };
        for (auto& v : seam.vertices) match_cost[bin(v.second)] += kVertexMatchBytes;
        for (auto& b : seam.borders) match_cost[bin(b.a)] += kBorderMatchBytes;
      }
      release(seam.vertices);
      release(seam.borders);
      const uint64_t b = summaries[c].memory_bytes;
      if (kept_bytes.fetch_add(b) + b <= kept_limit) {
        kept[c] = std::move(chunk);
      } else {
        kept_bytes.fetch_sub(b);
        // Spill the built chunk (encoded, compressed) instead of building it again.
        std::vector<uint8_t> bytes = encode_chunk(*chunk);
        chunk.reset();
        std::lock_guard<std::mutex> lock(spill_mutex);
        spill_at[c] = {spill->bytes(), bytes.size()};
        spill->write(bytes.data(), bytes.size());
      }
      if (current_rss_bytes() > trim_above) release_free_memory();
      tick(0.55, 0.2);
    });
  });
  if (cancel) throw Cancelled();
  scratch.clear();
  spill->close();
  records->close();
  temp_bytes += spill->bytes() + records->bytes();
}

}  // namespace import_detail
}  // namespace meshpipe
