#include "ops/mesh_info.h"

#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>
#include <mutex>
#include <sstream>
#include <unordered_map>

#include "core/memory.h"
#include "ooc/io/mesh_io.h"

namespace meshpipe {

MeshInfo mesh_info(const std::string& path, const ReadOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  LoadResult r = load_mesh(path, options);
  MeshInfo info;
  info.file = path;
  std::error_code ec;
  info.file_bytes = std::filesystem::file_size(path, ec);
  const auto& md = r.mesh.metadata();
  info.format = md.source_format;
  info.precision = r.mesh.precision();
  const BuildReport& b = r.build;
  info.vertices = b.input_vertices;
  info.referenced_vertices = b.referenced_vertices;
  info.faces = b.input_faces;
  info.faces_by_arity = b.arity_counts;
  info.edges = b.edges;
  info.boundary_edges = b.boundary_edges;
  info.boundary_loops = b.boundary_loops;
  info.components = b.components;
  info.nonmanifold_edges = b.nonmanifold_edges;
  info.nonmanifold_vertices = b.nonmanifold_vertices;
  info.degenerate_faces = b.degenerate_faces;
  info.inconsistent_edges = b.inconsistent_edges;
  info.split_vertices = b.split_vertices;
  info.vertices_added = b.vertices_added;
  info.dropped_faces = b.degenerate_faces;
  info.skipped_faces = r.read.skipped_faces;
  info.skipped_vertices = r.read.skipped_vertices;
  info.ignored_lines = r.read.ignored_lines;
  info.tristrips = r.read.tristrips;
  info.skipped_elements = r.read.skipped_elements;
  info.warnings = r.read.warnings;
  for (auto& a : md.vertex_attributes) info.vertex_attributes.push_back(a.name);
  for (auto& a : md.face_attributes) info.face_attributes.push_back(a.name);
  for (auto& a : md.corner_attributes) info.corner_attributes.push_back(a.name);
  // Bounds of the vertices as read (copies made by the split add nothing new).
  for (uint32_t i = 0; i < b.input_vertices; ++i)
    info.bbox.add(r.mesh.position(r.mesh.vertex_handle(i)));
  info.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  info.peak_rss_bytes = peak_rss_bytes();
  return info;
}

namespace {

std::string json_string(const std::string& s) {
  std::string o = "\"";
  for (unsigned char c : s) {
    switch (c) {
      case '"':
        o += "\\\"";
        break;
      case '\\':
        o += "\\\\";
        break;
      case '\n':
        o += "\\n";
        break;
      case '\t':
        o += "\\t";
        break;
      case '\r':
        o += "\\r";
        break;
      default:
        if (c < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof buf, "\\u%04x", c);
          o += buf;
        } else {
          o += static_cast<char>(c);
        }
    }
  }
  return o + "\"";
}

std::string json_number(double v) {
  if (!std::isfinite(v)) return "null";
  char buf[32];
  auto r = std::to_chars(buf, buf + sizeof buf, v);  // shortest text that reads back exactly
  return std::string(buf, r.ptr);
}

std::string json_vec(const Vec3& v, bool empty) {
  if (empty) return "null";
  return "[" + json_number(v[0]) + ", " + json_number(v[1]) + ", " + json_number(v[2]) + "]";
}

std::string json_list(const std::vector<std::string>& v) {
  std::string o = "[";
  for (size_t i = 0; i < v.size(); ++i) o += (i ? ", " : "") + json_string(v[i]);
  return o + "]";
}

std::string human_bytes(double b) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB"};
  int u = 0;
  while (b >= 1024 && u < 4) b /= 1024, ++u;
  char buf[32];
  std::snprintf(buf, sizeof buf, u ? "%.1f %s" : "%.0f %s", b, units[u]);
  return buf;
}

}  // namespace

std::string to_json(const MeshInfo& i) {
  std::ostringstream o;
  o << "{";
  o << "\"file\": " << json_string(i.file);
  o << ", \"format\": " << json_string(i.format);
  o << ", \"precision\": \"" << (i.precision == Precision::Float64 ? "float64" : "float32") << "\"";
  o << ", \"vertices\": " << i.vertices;
  o << ", \"referenced_vertices\": " << i.referenced_vertices;
  o << ", \"faces\": " << i.faces;
  o << ", \"faces_by_arity\": {";
  for (size_t k = 0; k < i.faces_by_arity.size(); ++k)
    o << (k ? ", " : "") << "\"" << i.faces_by_arity[k].first
      << "\": " << i.faces_by_arity[k].second;
  o << "}";
  o << ", \"edges\": " << i.edges;
  o << ", \"boundary_edges\": " << i.boundary_edges;
  o << ", \"boundary_loops\": " << i.boundary_loops;
  o << ", \"components\": " << i.components;
  o << ", \"nonmanifold_edges\": " << i.nonmanifold_edges;
  o << ", \"nonmanifold_vertices\": " << i.nonmanifold_vertices;
  o << ", \"degenerate_faces\": " << i.degenerate_faces;
  o << ", \"inconsistent_edges\": " << i.inconsistent_edges;
  o << ", \"split_vertices\": " << i.split_vertices;
  o << ", \"vertices_added_by_split\": " << i.vertices_added;
  o << ", \"dropped_faces\": " << i.dropped_faces;
  o << ", \"skipped_faces\": " << i.skipped_faces;
  o << ", \"skipped_vertices\": " << i.skipped_vertices;
  o << ", \"ignored_lines\": " << i.ignored_lines;
  o << ", \"tristrips\": " << i.tristrips;
  o << ", \"skipped_elements\": " << i.skipped_elements;
  o << ", \"vertex_attributes\": " << json_list(i.vertex_attributes);
  o << ", \"face_attributes\": " << json_list(i.face_attributes);
  o << ", \"corner_attributes\": " << json_list(i.corner_attributes);
  o << ", \"warnings\": " << json_list(i.warnings);
  o << ", \"bbox_min\": " << json_vec(i.bbox.min, i.bbox.empty());
  o << ", \"bbox_max\": " << json_vec(i.bbox.max, i.bbox.empty());
  o << ", \"file_bytes\": " << i.file_bytes;
  if (i.is_store) {
    o << ", \"chunks\": " << i.chunks;
    o << ", \"chunk_faces_min\": " << i.chunk_faces_min;
    o << ", \"chunk_faces_max\": " << i.chunk_faces_max;
    o << ", \"chunk_faces_mean\": " << json_number(i.chunk_faces_mean);
    o << ", \"seam_vertices\": " << i.seam_vertices;
    o << ", \"raw_bytes\": " << i.raw_bytes;
    o << ", \"compression_ratio\": "
      << json_number(i.file_bytes ? double(i.raw_bytes) / double(i.file_bytes) : 0.0);
    o << ", \"generation\": " << i.generation;
    o << ", \"lod_levels\": [";
    for (size_t k = 0; k < i.lod_levels.size(); ++k)
      o << (k ? ", " : "") << "{\"faces\": " << i.lod_levels[k].first
        << ", \"chunks\": " << i.lod_levels[k].second << "}";
    o << "]";
  }
  o << ", \"seconds\": " << json_number(i.seconds);
  o << ", \"peak_rss_bytes\": " << i.peak_rss_bytes;
  o << "}";
  return o.str();
}

std::string to_text(const MeshInfo& i) {
  std::ostringstream o;
  auto row = [&](const char* k, const std::string& v) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "  %-22s ", k);
    o << buf << v << "\n";
  };
  auto n = [](uint64_t v) { return std::to_string(v); };
  o << i.file << " (" << i.format << ", "
    << (i.precision == Precision::Float64 ? "float64" : "float32") << " positions, "
    << human_bytes(double(i.file_bytes)) << ")\n";
  row("vertices", n(i.vertices) + " (" + n(i.referenced_vertices) + " referenced by a face, " +
                      n(i.vertices - i.referenced_vertices) + " unreferenced)");
  std::string ar;
  for (auto& [k, c] : i.faces_by_arity) {
    std::string name = k == 3 ? "triangles" : k == 4 ? "quads" : std::to_string(k) + "-gons";
    ar += (ar.empty() ? "" : ", ") + n(c) + " " + name;
  }
  row("faces", n(i.faces) + (ar.empty() ? "" : " (" + ar + ")"));
  row("edges", n(i.edges));
  row("boundary edges", n(i.boundary_edges));
  row("boundary loops", n(i.boundary_loops));
  row("components", n(i.components));
  row("non-manifold edges",
      n(i.nonmanifold_edges) +
          (i.inconsistent_edges ? " (+" + n(i.inconsistent_edges) + " badly oriented)" : ""));
  row("non-manifold vertices", n(i.nonmanifold_vertices));
  if (i.split_vertices || i.vertices_added)
    row("split on import", n(i.split_vertices) + " vertices into " + n(i.vertices_added) +
                               " extra copies (one per extra fan)");
  row("degenerate faces", n(i.degenerate_faces) + (i.degenerate_faces ? " (dropped)" : ""));
  if (i.skipped_faces || i.skipped_vertices)
    row("skipped (lenient)",
        n(i.skipped_faces) + " faces, " + n(i.skipped_vertices) + " bad vertices");
  if (i.tristrips) row("tristrips", n(i.tristrips) + " expanded into triangles");
  if (i.skipped_elements) row("unknown elements", n(i.skipped_elements) + " skipped");
  if (i.ignored_lines) row("ignored lines", n(i.ignored_lines));
  auto join = [](const std::vector<std::string>& v) {
    std::string s;
    for (auto& x : v) s += (s.empty() ? "" : ", ") + x;
    return s.empty() ? std::string("-") : s;
  };
  row("vertex attributes", join(i.vertex_attributes));
  row("face attributes", join(i.face_attributes));
  if (!i.corner_attributes.empty()) row("corner attributes", join(i.corner_attributes));
  char buf[160];
  if (i.bbox.empty()) {
    row("bounding box", "empty");
  } else {
    std::snprintf(buf, sizeof buf, "[%.9g, %.9g, %.9g] - [%.9g, %.9g, %.9g]", i.bbox.min[0],
                  i.bbox.min[1], i.bbox.min[2], i.bbox.max[0], i.bbox.max[1], i.bbox.max[2]);
    row("bounding box", buf);
    std::snprintf(buf, sizeof buf, "%.9g", i.bbox.diagonal());
    row("diagonal", buf);
  }
  if (i.is_store) {
    row("chunks", n(i.chunks) + " (faces per chunk: min " + n(i.chunk_faces_min) + ", mean " +
                      n(uint64_t(i.chunk_faces_mean + 0.5)) + ", max " + n(i.chunk_faces_max) +
                      ")");
    row("seam vertices", n(i.seam_vertices));
    std::snprintf(buf, sizeof buf, "%s on disk, %s raw (compression %.2fx)",
                  human_bytes(double(i.file_bytes)).c_str(),
                  human_bytes(double(i.raw_bytes)).c_str(),
                  i.file_bytes ? double(i.raw_bytes) / double(i.file_bytes) : 0.0);
    row("store", buf);
    row("generation", n(i.generation));
    if (!i.lod_levels.empty()) {
      std::string l = n(i.lod_levels.size()) + ":";
      for (size_t k = 0; k < i.lod_levels.size(); ++k)
        l += (k ? ", " : " ") + n(i.lod_levels[k].first) + " faces in " +
             n(i.lod_levels[k].second) + (i.lod_levels[k].second == 1 ? " chunk" : " chunks");
      row("levels of detail", l);
    }
  }
  for (auto& w : i.warnings) row("warning", w);
  std::snprintf(buf, sizeof buf, "%.3f s, peak memory %s", i.seconds,
                human_bytes(double(i.peak_rss_bytes)).c_str());
  row("took", buf);
  return o.str();
}

}  // namespace meshpipe
