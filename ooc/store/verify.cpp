// verify_store: checksums, per-chunk topology and seam tables, and cross-chunk seam agreement.
//
// Chunks are checked one at a time; of each, only a small seam summary (seam vertices and
// border halfedges with the global ids of their ends) is kept for the cross-chunk pass, so
// memory stays at one decoded chunk plus the seams of the whole store.
#include <algorithm>
#include <numeric>
#include <optional>

#include "core/selection.h"
#include "ooc/store/chunk_codec.h"
#include "ooc/store/store.h"
#include "ooc/store/store_io.h"

namespace meshpipe {

namespace {

constexpr size_t kMaxProblemsPerChunk = 50;

/// What the cross-chunk pass needs of one chunk.
struct SeamSummary {
  bool valid = false;
  // Seam vertices ordered by global id.
  std::vector<uint64_t> global;
  std::vector<uint32_t> local, owner;
  std::vector<uint32_t> copy_offsets{0};
  std::vector<uint32_t> copies;  ///< sorted per vertex
  // Border halfedges ordered by local halfedge.
  std::vector<uint32_t> border, twin_chunk, twin_halfedge;
  std::vector<uint64_t> gfrom, gto;  ///< global ids of the ends of each border halfedge

  int64_t find_global(uint64_t g) const {
    auto it = std::lower_bound(global.begin(), global.end(), g);
    return (it != global.end() && *it == g) ? it - global.begin() : -1;
  }
  int64_t find_border(uint32_t h) const {
    auto it = std::lower_bound(border.begin(), border.end(), h);
    return (it != border.end() && *it == h) ? it - border.begin() : -1;
  }
};

class Reporter {
 public:
  explicit Reporter(VerifyReport& r) : r_(r) {}
  void begin_chunk() { n_ = 0; }
  void add(uint32_t chunk, const std::string& section, const std::string& what) {
    ++n_;
    if (n_ <= kMaxProblemsPerChunk)
      r_.problems.push_back("chunk " + std::to_string(chunk) + " section '" + section +
                            "': " + what);
  }
  void end_chunk(uint32_t chunk) {
    if (n_ > kMaxProblemsPerChunk)
      r_.problems.push_back("chunk " + std::to_string(chunk) + ": " +
                            std::to_string(n_ - kMaxProblemsPerChunk) + " more problems");
  }
  void corrupt(const CorruptError& e) {
    add(e.chunk(), e.section(), e.detail() + " (" + e.file() + ")");
  }

 private:
  VerifyReport& r_;
  size_t n_ = 0;
};

std::string str(uint64_t v) {
  return std::to_string(v);
}

/// Checks of one decoded chunk on its own; fills the summary.
void check_chunk(const Chunk& c, const ChunkInfo& info, size_t n_chunks, Reporter& rep,
                 SeamSummary& sum) {
  const HalfedgeMesh& m = c.mesh;
  const uint32_t id = c.id;

  TopologyCheck topo = m.check_topology();
  for (auto& e : topo.errors) rep.add(id, "connectivity", e);
  const bool topo_ok = topo.ok();

  if (c.global_ids.size() != m.vertices_size())
    rep.add(id, "global_ids",
            str(c.global_ids.size()) + " ids for " + str(m.vertices_size()) + " vertices");
  {
    std::vector<uint64_t> g = c.global_ids;
    std::sort(g.begin(), g.end());
    auto d = std::adjacent_find(g.begin(), g.end());
    if (d != g.end()) rep.add(id, "global_ids", "global id " + str(*d) + " is used twice");
  }

  const SeamTable& s = c.seams;
  const size_t nv = m.vertices_size(), nh = m.halfedges_size();
  // Problems that make the table unusable for the cross-chunk pass (indices out of range);
  // other problems are reported and the cross-chunk pass still runs.
  bool seams_usable = true;
  auto bad = [&](const std::string& section, const std::string& what) {
    rep.add(id, section, what);
  };
  for (size_t i = 0; i < s.n_seam_vertices(); ++i) {
    const uint32_t v = s.vertex_local[i];
    const std::string who = "seam vertex " + str(i) + " (local " + str(v) + ")";
    if (i > 0 && v <= s.vertex_local[i - 1]) bad("seams.vertex_local", "not sorted at " + who);
    if (v >= nv) {
      bad("seams.vertex_local", who + " is out of range");
      seams_usable = false;
      continue;
    }
    if (v < c.global_ids.size() && s.vertex_global[i] != c.global_ids[v])
      bad("seams.vertex_global", who + " has global id " + str(s.vertex_global[i]) +
                                     " but global_ids says " + str(c.global_ids[v]));
    const uint32_t* b = s.copy_chunks.data() + s.copy_offsets[i];
    const uint32_t* e = s.copy_chunks.data() + s.copy_offsets[i + 1];
    if (b == e) bad("seams.copy_chunks", who + " has no copy in another chunk");
    bool owner_listed = s.vertex_owner[i] == id;
    std::vector<uint32_t> cs(b, e);
    std::sort(cs.begin(), cs.end());
    if (std::adjacent_find(cs.begin(), cs.end()) != cs.end())
      bad("seams.copy_chunks", who + " lists a chunk twice");
    for (uint32_t d : cs) {
      if (d == id) bad("seams.copy_chunks", who + " lists its own chunk as a copy");
      if (d >= n_chunks) bad("seams.copy_chunks", who + " lists unknown chunk " + str(d));
      if (d == s.vertex_owner[i]) owner_listed = true;
    }
    if (!owner_listed)
      bad("seams.vertex_owner",
          who + " is owned by chunk " + str(s.vertex_owner[i]) + ", which holds no copy of it");
  }
  for (size_t i = 0; i < s.n_border_halfedges(); ++i) {
    const uint32_t h = s.border_halfedge[i];
    const std::string who = "border halfedge " + str(h);
    if (i > 0 && h <= s.border_halfedge[i - 1])
      bad("seams.border_halfedge", "not sorted at " + who);
    if (h >= nh) {
      bad("seams.border_halfedge", who + " is out of range");
      seams_usable = false;
      continue;
    }
    if (!m.is_boundary(m.halfedge_handle(h)))
      bad("seams.border_halfedge", who + " is not a boundary halfedge of the chunk mesh");
    const uint32_t d = s.twin_chunk[i];
    if (d == id) bad("seams.twin_chunk", who + " has its twin in its own chunk");
    if (d >= n_chunks) bad("seams.twin_chunk", who + " has its twin in unknown chunk " + str(d));
    if (!topo_ok) continue;
    const uint32_t ends[2] = {m.from_vertex(m.halfedge_handle(h)).idx(),
                              m.to_vertex(m.halfedge_handle(h)).idx()};
    for (uint32_t v : ends) {
      int64_t sv = s.find_vertex(v);
      if (sv < 0) {
        bad("seams.border_halfedge", who + ": its end vertex " + str(v) + " is no seam vertex");
        continue;
      }
      const uint32_t* b = s.copy_chunks.data() + s.copy_offsets[sv];
      const uint32_t* e = s.copy_chunks.data() + s.copy_offsets[sv + 1];
      if (std::find(b, e, d) == e)
        bad("seams.border_halfedge",
            who + ": its end vertex " + str(v) + " has no copy in the twin's chunk " + str(d));
    }
  }

  // The manifest entry must describe this chunk.
  if (topo_ok) {
    ChunkInfo got = chunk_info(c);
    auto cmp = [&](const char* what, uint64_t a, uint64_t b) {
      if (a != b)
        rep.add(
            id, "manifest entry",
            std::string(what) + " is " + str(b) + " in the manifest, " + str(a) + " in the chunk");
    };
    cmp("vertices", got.vertices, info.vertices);
    cmp("owned_vertices", got.owned_vertices, info.owned_vertices);
    cmp("faces", got.faces, info.faces);
    cmp("edges", got.edges, info.edges);
    cmp("owned_edges", got.owned_edges, info.owned_edges);
    cmp("boundary_edges", got.boundary_edges, info.boundary_edges);
    cmp("seam_vertices", got.seam_vertices, info.seam_vertices);
    cmp("border_halfedges", got.border_halfedges, info.border_halfedges);
    if (got.bounds.min != info.bounds.min || got.bounds.max != info.bounds.max)
      rep.add(id, "manifest entry", "bounds differ from the chunk's vertices");
  }

  if (!seams_usable || !topo_ok || c.global_ids.size() != nv) return;

  // Summary for the cross-chunk pass.
  const size_t ns = s.n_seam_vertices();
  std::vector<size_t> order(ns);
  std::iota(order.begin(), order.end(), size_t(0));
  std::sort(order.begin(), order.end(),
            [&](size_t a, size_t b) { return s.vertex_global[a] < s.vertex_global[b]; });
  for (size_t k = 0; k < ns; ++k) {
    const size_t i = order[k];
    if (k > 0 && s.vertex_global[i] == sum.global.back()) {
      rep.add(id, "seams.vertex_global", "global id " + str(s.vertex_global[i]) + " is twice");
      return;
    }
    sum.global.push_back(s.vertex_global[i]);
    sum.local.push_back(s.vertex_local[i]);
    sum.owner.push_back(s.vertex_owner[i]);
    std::vector<uint32_t> cs(s.copy_chunks.begin() + s.copy_offsets[i],
                             s.copy_chunks.begin() + s.copy_offsets[i + 1]);
    std::sort(cs.begin(), cs.end());
    sum.copies.insert(sum.copies.end(), cs.begin(), cs.end());
    sum.copy_offsets.push_back(static_cast<uint32_t>(sum.copies.size()));
  }
  // Border halfedges in halfedge order (the table may be unsorted, which was reported).
  std::vector<size_t> border_order(s.n_border_halfedges());
  std::iota(border_order.begin(), border_order.end(), size_t(0));
  std::stable_sort(border_order.begin(), border_order.end(),
                   [&](size_t a, size_t b) { return s.border_halfedge[a] < s.border_halfedge[b]; });
  for (size_t i : border_order) {
    const uint32_t h = s.border_halfedge[i];
    Halfedge hh = m.halfedge_handle(h);
    sum.border.push_back(h);
    sum.twin_chunk.push_back(s.twin_chunk[i]);
    sum.twin_halfedge.push_back(s.twin_halfedge[i]);
    sum.gfrom.push_back(c.global_ids[m.from_vertex(hh).idx()]);
    sum.gto.push_back(c.global_ids[m.to_vertex(hh).idx()]);
  }
  sum.valid = true;
}

/// Cross-chunk checks of chunk `c` against its neighbours' summaries.
void cross_check(uint32_t c, const std::vector<SeamSummary>& all, Reporter& rep) {
  const SeamSummary& s = all[c];
  for (size_t i = 0; i < s.global.size(); ++i) {
    const uint64_t g = s.global[i];
    const std::string who = "seam vertex " + str(s.local[i]) + " (global id " + str(g) + ")";
    std::vector<uint32_t> set_here(s.copies.begin() + s.copy_offsets[i],
                                   s.copies.begin() + s.copy_offsets[i + 1]);
    set_here.insert(std::lower_bound(set_here.begin(), set_here.end(), c), c);
    for (uint32_t k = s.copy_offsets[i]; k < s.copy_offsets[i + 1]; ++k) {
      const uint32_t d = s.copies[k];
      if (d >= all.size() || !all[d].valid) continue;  // reported with chunk d
      const SeamSummary& o = all[d];
      const int64_t j = o.find_global(g);
      if (j < 0) {
        rep.add(c, "seams.copy_chunks",
                who + " has a copy in chunk " + str(d) + ", but chunk " + str(d) +
                    " has no seam vertex with that global id");
        continue;
      }
      if (o.owner[j] != s.owner[i])
        rep.add(c, "seams.vertex_owner",
                who + " is owned by chunk " + str(s.owner[i]) + " here but by chunk " +
                    str(o.owner[j]) + " in chunk " + str(d));
      std::vector<uint32_t> set_there(o.copies.begin() + o.copy_offsets[j],
                                      o.copies.begin() + o.copy_offsets[j + 1]);
      set_there.insert(std::lower_bound(set_there.begin(), set_there.end(), d), d);
      if (set_there != set_here) {
        const bool lists_c = std::binary_search(o.copies.begin() + o.copy_offsets[j],
                                                o.copies.begin() + o.copy_offsets[j + 1], c);
        rep.add(c, "seams.copy_chunks",
                who + ": chunk " + str(d) +
                    (lists_c ? " lists a different set of copies"
                             : " does not list chunk " + str(c) + " among its copies"));
      }
    }
  }
  for (size_t i = 0; i < s.border.size(); ++i) {
    const uint32_t h = s.border[i], d = s.twin_chunk[i], t = s.twin_halfedge[i];
    if (d >= all.size() || !all[d].valid) continue;
    const std::string who =
        "border halfedge " + str(h) + " (twin: chunk " + str(d) + " halfedge " + str(t) + ")";
    const SeamSummary& o = all[d];
    const int64_t j = o.find_border(t ^ 1u);
    if (j < 0) {
      rep.add(c, "seams.twin_halfedge",
              who + ": the opposite of the twin is not a border halfedge of chunk " + str(d));
      continue;
    }
    if (o.twin_chunk[j] != c || o.twin_halfedge[j] != (h ^ 1u))
      rep.add(c, "seams.twin_halfedge",
              who + ": chunk " + str(d) + " pairs halfedge " + str(t ^ 1u) + " with chunk " +
                  str(o.twin_chunk[j]) + " halfedge " + str(o.twin_halfedge[j]) +
                  ", not with halfedge " + str(h ^ 1u) + " here");
    if (o.gfrom[j] != s.gto[i] || o.gto[j] != s.gfrom[i])
      rep.add(c, "seams.twin_halfedge",
              who + ": runs from global vertex " + str(s.gfrom[i]) + " to " + str(s.gto[i]) +
                  " here, but the twin does not join the same vertices");
  }
}

/// The bytes of `file` (relative to the store at `path`) if they are what the manifest says
/// (`size` bytes, xxHash64 `checksum`); else none, and a problem "<where>: ..." reported.
std::optional<std::vector<uint8_t>> read_listed(const std::string& path, const std::string& file,
                                                uint64_t size, uint64_t checksum,
                                                const std::string& where, VerifyReport& report) {
  const std::string full = path + "/" + file;
  std::vector<uint8_t> bytes;
  try {
    bytes = store_io::read_file(full);
  } catch (const IoError& e) {
    report.problems.push_back(where + ": " + e.what());
    return std::nullopt;
  }
  report.bytes_checked += bytes.size();
  if (bytes.size() != size || xxhash64(bytes.data(), bytes.size()) != checksum) {
    report.problems.push_back(where + ": size or checksum does not match the manifest (" + full +
                              ")");
    return std::nullopt;
  }
  return bytes;
}

}  // namespace

VerifyReport verify_store(const std::string& path, const ProgressFn& progress) {
  VerifyReport report;
  Reporter rep(report);
  Manifest m;
  try {
    m = store_io::read_manifest(path);
  } catch (const FormatError& e) {
    report.problems.push_back(std::string("manifest: ") + e.what());
    return report;
  }
  const size_t n = m.chunks.size();
  std::vector<SeamSummary> summaries(n);
  auto tick = [&](double f) {
    if (progress && !progress(f)) throw Cancelled();
  };
  tick(0);
  for (size_t i = 0; i < n; ++i) {
    const ChunkInfo& info = m.chunks[i];
    const uint32_t id = static_cast<uint32_t>(i);
    rep.begin_chunk();
    [&] {
      if (info.id != id) rep.add(id, "manifest entry", "entry has id " + str(info.id));
      if (info.file.empty()) {
        rep.add(id, "file", "the manifest names no file for this chunk");
        return;
      }
      const std::string file = path + "/" + info.file;
      std::vector<uint8_t> bytes;
      try {
        bytes = store_io::read_file(file);
      } catch (const IoError& e) {
        rep.add(id, "file", e.what());
        return;
      }
      report.bytes_checked += bytes.size();
      if (bytes.size() != info.file_bytes)
        rep.add(id, "file",
                "file has " + str(bytes.size()) + " bytes, the manifest says " +
                    str(info.file_bytes) + " (" + file + ")");
      else if (xxhash64(bytes.data(), bytes.size()) != info.checksum)
        rep.add(id, "file", "whole-file checksum does not match the manifest (" + file + ")");
      try {
        ChunkFileReader r(std::move(bytes), file, id);
        bool sections_ok = true;
        for (const SectionInfo& s : r.sections()) {
          try {
            r.check(s);
          } catch (const CorruptError& e) {
            rep.corrupt(e);
            sections_ok = false;
          }
        }
        if (!sections_ok) return;
        Chunk c = decode_chunk(r);
        ++report.chunks_checked;
        check_chunk(c, info, n, rep, summaries[i]);
      } catch (const CorruptError& e) {
        rep.corrupt(e);
      }
    }();
    rep.end_chunk(id);
    tick(0.95 * double(i + 1) / double(n));
  }
  for (size_t i = 0; i < n; ++i) {
    if (!summaries[i].valid) continue;
    rep.begin_chunk();
    cross_check(static_cast<uint32_t>(i), summaries, rep);
    rep.end_chunk(static_cast<uint32_t>(i));
  }
  // The store's counts must be the sums of its chunks' (n_vertices() and the others answer
  // from them without reading a chunk).
  if (report.chunks_checked == n) {
    uint64_t v = 0, f = 0, e = 0, b = 0;
    for (const ChunkInfo& c : m.chunks)
      v += c.owned_vertices, f += c.faces, e += c.owned_edges, b += c.boundary_edges;
    auto total = [&](const char* what, uint64_t said, uint64_t sum) {
      if (said != sum)
        report.problems.push_back(std::string("manifest: ") + what + " is " + str(said) +
                                  ", its chunks have " + str(sum));
    };
    total("vertices", m.vertices, v);
    total("faces", m.faces, f);
    total("edges", m.edges, e);
    total("boundary_edges", m.boundary_edges, b);
  }
  // Saved selections: checksum, and a layout that fits the chunks (the bitset has one entry
  // per chunk, sized like the chunk's elements of its kind).
  for (const SavedSelection& sel : m.selections) {
    const std::string where = "selection '" + sel.name + "'";
    const std::string file = path + "/" + sel.file;
    const std::optional<std::vector<uint8_t>> bytes =
        read_listed(path, sel.file, sel.bytes, sel.checksum, where, report);
    if (!bytes) continue;
    try {
      ChunkedBitset b = ChunkedBitset::parse(*bytes, file);
      if (b.n_chunks() != n) {
        report.problems.push_back(where + ": has " + str(b.n_chunks()) + " chunks, the store " +
                                  str(n));
        continue;
      }
      for (size_t i = 0; i < n; ++i) {
        const ChunkInfo& c = m.chunks[i];
        const uint64_t expect = sel.kind == ElementKind::Vertex ? c.vertices
                                : sel.kind == ElementKind::Face ? c.faces
                                : sel.kind == ElementKind::Edge ? c.edges
                                                                : 2 * c.edges;
        if (b.chunk_size(static_cast<uint32_t>(i)) != expect) {
          report.problems.push_back(
              where + ": chunk " + str(i) + " has " + str(b.chunk_size(static_cast<uint32_t>(i))) +
              " entries, the chunk " + str(expect) + " elements (saved before the mesh changed?)");
          break;
        }
      }
    } catch (const FormatError& e) {
      report.problems.push_back(where + ": " + e.what());
    }
  }
  // Levels of detail: each level's chunk files, checked as files and decoded to a valid mesh,
  // and the face counts the manifest gives them.
  for (size_t k = 0; k < m.lod.size(); ++k) {
    const LodLevel& l = m.lod[k];
    uint64_t faces = 0;
    bool all_read = true;
    for (size_t i = 0; i < l.chunks.size(); ++i) {
      const ChunkInfo& info = l.chunks[i];
      const std::string where = "level of detail " + str(k) + " chunk " + str(i);
      std::optional<std::vector<uint8_t>> bytes =
          read_listed(path, info.file, info.file_bytes, info.checksum, where, report);
      if (!bytes) {
        all_read = false;
        continue;
      }
      try {
        ChunkFileReader r(std::move(*bytes), path + "/" + info.file, info.id);
        Chunk c = decode_chunk(r);
        const TopologyCheck t = c.mesh.check_topology();
        if (!t.ok()) report.problems.push_back(where + ": " + t.errors.front());
        faces += c.mesh.n_faces();
      } catch (const CorruptError& e) {
        report.problems.push_back(where + ": " + e.what());
        all_read = false;
      }
    }
    if (all_read && faces != l.faces)
      report.problems.push_back("level of detail " + str(k) + ": its chunks have " + str(faces) +
                                " faces, the manifest says " + str(l.faces));
  }
  tick(1);
  return report;
}

}  // namespace meshpipe
