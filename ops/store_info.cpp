// `meshpipe info` of a store: the file report's counts computed chunk by chunk.
#include <algorithm>
#include <chrono>
#include <functional>
#include <map>
#include <mutex>
#include <tuple>
#include <unordered_map>

#include "core/memory.h"
#include "ooc/chunked_mesh.h"
#include "ops/mesh_info.h"

namespace meshpipe {

MeshInfo store_info(const std::string& store_path, uint64_t budget, const ProgressFn& progress,
                    CacheStats* cache_stats) {
  const auto t0 = std::chrono::steady_clock::now();
  ChunkedMesh mesh = ChunkedMesh::open(store_path, budget);
  const Manifest& man = *mesh.manifest();
  MeshInfo info;
  info.file = store_path;
  info.is_store = true;
  info.format = "meshpipe-store v" + std::to_string(man.format_version);
  info.precision = man.precision;
  info.generation = man.generation;
  for (const LodLevel& l : man.lod) info.lod_levels.emplace_back(l.faces, l.chunks.size());
  info.vertices = man.vertices;
  info.faces = man.faces;
  info.edges = man.edges;
  info.boundary_edges = man.boundary_edges;
  info.seam_vertices = man.seam_vertices;
  info.bbox = man.bbox;
  info.chunks = man.chunks.size();
  auto rep = [&](const char* k) {
    auto it = man.import_report.find(k);
    return it == man.import_report.end() ? uint64_t(0) : it->second;
  };
  info.degenerate_faces = rep("degenerate_faces");
  info.nonmanifold_edges = rep("nonmanifold_edges");
  info.split_vertices = rep("split_vertices");
  info.skipped_faces = rep("skipped_faces");
  info.skipped_vertices = rep("skipped_vertices");
  info.chunk_faces_min = info.chunks ? ~uint64_t(0) : 0;
  for (auto& c : man.chunks) {
    info.file_bytes += c.file_bytes;
    info.raw_bytes += c.raw_bytes;
    info.chunk_faces_min = std::min(info.chunk_faces_min, c.faces);
    info.chunk_faces_max = std::max(info.chunk_faces_max, c.faces);
  }
  info.chunk_faces_mean = info.chunks ? double(man.faces) / double(info.chunks) : 0.0;
  for (auto& a : man.source.vertex_attributes) info.vertex_attributes.push_back(a.name);
  for (auto& a : man.source.face_attributes) info.face_attributes.push_back(a.name);
  for (auto& a : man.source.corner_attributes) info.corner_attributes.push_back(a.name);

  // Chunk by chunk: arities, referenced vertices, and the true boundary edges (by global
  // vertex ids) whose connected groups are the boundary loops.
  std::mutex m;
  std::map<uint32_t, uint64_t> arity;
  std::vector<std::pair<uint64_t, uint64_t>> boundary;
  uint64_t referenced = 0;
  // Components: faces grouped per chunk (union-find on local vertices), then groups of
  // different chunks joined through their seam vertices (by global id).
  std::vector<uint64_t> group_base(man.chunks.size() + 1, 0);
  std::vector<uint32_t> groups_of(man.chunks.size(), 0);
  std::vector<std::tuple<uint64_t, uint32_t, uint32_t>> seam_groups;  // global, chunk, group
  mesh.for_each_chunk(
      [&](const Chunk& c) {
        std::map<uint32_t, uint64_t> a;
        std::vector<std::pair<uint64_t, uint64_t>> b;
        uint64_t ref = 0;
        for (Face f : c.mesh.faces()) ++a[static_cast<uint32_t>(c.mesh.valence(f))];
        for (Vertex v : c.mesh.vertices())
          if (c.owns(v) && !c.mesh.is_isolated(v)) ++ref;
        for (Halfedge h : c.mesh.halfedges())
          if (c.mesh.is_boundary(h) && c.seams.find_border(h.idx()) < 0)
            b.emplace_back(c.global_ids[c.mesh.from_vertex(h).idx()],
                           c.global_ids[c.mesh.to_vertex(h).idx()]);
        // Local face groups.
        const HalfedgeMesh& hm = c.mesh;
        std::vector<uint32_t> parent(hm.vertices_size());
        for (uint32_t i = 0; i < parent.size(); ++i) parent[i] = i;
        auto find = [&](uint32_t x) {
          while (parent[x] != x) x = parent[x] = parent[parent[x]];
          return x;
        };
        for (Face f : hm.faces()) {
          uint32_t first = Handle::kInvalidIndex;
          for (Vertex v : hm.vertices(f)) {
            if (first == Handle::kInvalidIndex)
              first = find(v.idx());
            else
              parent[find(v.idx())] = first = find(first);
          }
        }
        std::vector<uint32_t> label(hm.vertices_size(), Handle::kInvalidIndex);
        uint32_t n_groups = 0;
        for (Vertex v : hm.vertices()) {
          if (hm.is_isolated(v)) continue;
          uint32_t r = find(v.idx());
          if (label[r] == Handle::kInvalidIndex) label[r] = n_groups++;
        }
        std::vector<std::tuple<uint64_t, uint32_t, uint32_t>> sg;
        for (size_t i = 0; i < c.seams.n_seam_vertices(); ++i) {
          const uint32_t l = c.seams.vertex_local[i];
          if (hm.is_isolated(hm.vertex_handle(l))) continue;
          sg.emplace_back(c.seams.vertex_global[i], c.id, label[find(l)]);
        }
        std::lock_guard<std::mutex> lock(m);
        groups_of[c.id] = n_groups;
        seam_groups.insert(seam_groups.end(), sg.begin(), sg.end());
        for (auto& [k, n] : a) arity[k] += n;
        boundary.insert(boundary.end(), b.begin(), b.end());
        referenced += ref;
      },
      progress);
  {
    for (size_t c = 0; c < groups_of.size(); ++c) group_base[c + 1] = group_base[c] + groups_of[c];
    std::vector<uint64_t> parent(group_base.back());
    for (uint64_t i = 0; i < parent.size(); ++i) parent[i] = i;
    auto find = [&](uint64_t x) {
      while (parent[x] != x) x = parent[x] = parent[parent[x]];
      return x;
    };
    std::sort(seam_groups.begin(), seam_groups.end());
    for (size_t i = 1; i < seam_groups.size(); ++i) {
      if (std::get<0>(seam_groups[i]) != std::get<0>(seam_groups[i - 1])) continue;
      const uint64_t a =
          find(group_base[std::get<1>(seam_groups[i])] + std::get<2>(seam_groups[i]));
      const uint64_t b =
          find(group_base[std::get<1>(seam_groups[i - 1])] + std::get<2>(seam_groups[i - 1]));
      if (a != b) parent[a] = b;
    }
    for (uint64_t i = 0; i < parent.size(); ++i) info.components += (find(i) == i);
  }
  info.faces_by_arity.assign(arity.begin(), arity.end());
  info.referenced_vertices = referenced;
  {
    std::unordered_map<uint64_t, uint64_t> parent;
    std::function<uint64_t(uint64_t)> find = [&](uint64_t x) {
      while (parent[x] != x) x = parent[x] = parent[parent[x]];
      return x;
    };
    for (auto& [a, b] : boundary) {
      parent.try_emplace(a, a);
      parent.try_emplace(b, b);
      uint64_t ra = find(a), rb = find(b);
      if (ra != rb) parent[ra] = rb;
    }
    for (auto& [k, v] : parent) info.boundary_loops += (find(k) == k);
  }
  if (cache_stats) *cache_stats = mesh.cache()->stats();
  info.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  info.peak_rss_bytes = peak_rss_bytes();
  return info;
}

}  // namespace meshpipe
