// Simplification drivers. The collapse engine (ops/simplify_qem.cpp) follows Garland and
// Heckbert, "Surface Simplification Using Quadric Error Metrics", SIGGRAPH 1997. The
// out-of-core scheme follows the chunk-and-lock approach of P. Cignoni, C. Rocchini, C.
// Montani, R. Scopigno, "External Memory Management and Simplification of Huge Meshes", IEEE
// TVCG 9(4) 2003, and Nexus/Nanite: chunks are simplified independently with their seams
// locked, then neighbouring chunks are merged (up the kd-tree of the partition) so that the
// former seams become interior and are simplified in the next pass.
#include "ops/simplify.h"

#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <map>
#include <mutex>
#include <numeric>
#include <tuple>
#include <unordered_map>

#include "core/huge_alloc.h"
#include "core/memory.h"
#include "ooc/chunked_mesh.h"
#include "ooc/exec.h"
#include "ooc/seam_match.h"
#include "ops/simplify_qem.h"

namespace meshpipe {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

void check_options(const SimplifyOptions& o) {
  if (o.ratio < 0 || o.ratio > 1)
    throw InvalidArgument("simplify: ratio must be in (0, 1], got " + std::to_string(o.ratio));
  for (double x :
       {o.max_error, o.aspect_ratio, o.edge_length, o.normal_deviation, o.hausdorff_error})
    if (!(x >= 0) || !std::isfinite(x))
      throw InvalidArgument("simplify: limits must be finite and >= 0 (0 = off)");
}

/// What a run aims at: `faces` faces, or if `vertices` is set, that many vertices in all
/// (those no face uses included: they are kept).
struct Target {
  uint64_t faces = 0, vertices = 0;
};

/// The target of the options for a mesh of `faces` faces and `vertices` vertices.
Target target_of(const SimplifyOptions& o, uint64_t faces, uint64_t vertices) {
  if (o.n_faces) return {std::min(o.n_faces, faces), 0};
  if (o.n_vertices) return {0, std::min(o.n_vertices, vertices)};
  if (o.ratio > 0) return {uint64_t(std::llround(double(faces) * o.ratio)), 0};
  return {faces / 2, 0};
}

/// The faces that a vertex target comes to, about, from a mesh of `faces` faces and `vertices`
/// vertices: each collapse removes one vertex and two faces (one on a boundary).
uint64_t faces_for(const Target& t, uint64_t faces, uint64_t vertices) {
  if (!t.vertices) return t.faces;
  if (vertices <= t.vertices) return faces;
  const uint64_t drop = 2 * (vertices - t.vertices);
  return faces > drop ? faces - drop : 0;
}

/// A vertex target must leave room for the surface: more than the vertices no face uses.
void check_room(const Target& t, uint64_t unreferenced, uint64_t vertices) {
  if (t.vertices && t.vertices < vertices && t.vertices <= unreferenced)
    throw InvalidArgument("simplify: n_vertices " + std::to_string(t.vertices) +
                          " leaves no vertex for the surface: " + std::to_string(unreferenced) +
                          " vertices are used by no face (they are kept and counted; delete "
                          "them first, or ask for more)");
}

/// The engine's target, for a mesh with `unreferenced` vertices no face uses.
void aim(qem::Limits& L, const Target& t, uint64_t unreferenced) {
  L.target_faces = t.vertices ? 0 : t.faces;
  L.target_vertices =
      t.vertices ? std::max<uint64_t>(1, t.vertices - std::min(t.vertices, unreferenced)) : 0;
}

/// Vertices of `m` no face uses.
uint64_t unreferenced_vertices(const HalfedgeMesh& m) {
  uint64_t n = 0;
  for (Vertex v : m.vertices()) n += m.is_isolated(v);
  return n;
}

qem::Limits limits_of(const SimplifyOptions& o) {
  qem::Limits L;
  L.max_error = o.max_error;
  L.aspect_ratio = o.aspect_ratio;
  L.edge_length = o.edge_length;
  L.normal_deviation_deg = o.normal_deviation;
  L.hausdorff = o.hausdorff_error;
  L.max_valence = o.max_valence;
  L.volume_cost = o.cost == SimplifyCost::kVolume;
  // fitting moves vertices after the guards have checked them: only without such guards
  const bool guarded =
      o.aspect_ratio > 0 || o.edge_length > 0 || o.normal_deviation > 0 || o.hausdorff_error > 0;
  L.fit_iterations = guarded ? 0 : o.fit_iterations;
  return L;
}

/// A chunk mesh as a triangle soup (polygons fanned), with each triangle's source face.
///
/// A mesh with per-corner (halfedge) properties is split into wedges: the corners of a vertex
/// with equal values make one soup vertex, so that the values ride with the vertices through
/// the collapses; a vertex with more than one wedge (on a UV seam) is locked by the caller
/// (seam_vertex()). A mesh with halfedge or edge properties also records, per triangle, the
/// mesh halfedge pointing to each corner and which of its sides are sides of the face, so
/// that the rebuilt mesh can take its corner and edge values.
struct Soup {
  std::vector<Vec3> points;
  std::vector<std::array<uint32_t, 3>> tris;
  std::vector<uint32_t> source;  // face index of each triangle
  // (empty unless the mesh has halfedge or edge properties)
  std::vector<uint32_t> vertex_of;  // per soup vertex: its mesh vertex (empty: the same index)
  std::vector<uint32_t> corner_of;  // per soup vertex: a halfedge pointing to one of its
                                    // corners (the wedge's values), ~0u for none
  std::vector<uint8_t> split;       // per mesh vertex: 1 if it has several wedges
  std::vector<std::array<uint32_t, 3>> tri_he;  // per triangle: halfedge pointing to corner k
  std::vector<uint8_t> tri_sides;  // per triangle: bit k if its side ending at corner k is the
                                   // face's
  bool corners() const { return !tri_he.empty(); }
  uint32_t mesh_vertex(uint32_t w) const { return vertex_of.empty() ? w : vertex_of[w]; }
  bool seam_vertex(uint32_t v) const { return !split.empty() && split[v]; }
};

/// The user arrays of a property container ("mp:" ones left out).
std::vector<const BasePropertyArray*> user_arrays(const PropertyContainer& c) {
  std::vector<const BasePropertyArray*> out;
  for (const auto& a : c.arrays())
    if (a->name().compare(0, 3, "mp:") != 0) out.push_back(a.get());
  return out;
}

Soup soup_of(const HalfedgeMesh& m) {
  Soup s;  // (on huge pages: fresh memory's first writes are most of the cost here)
  const std::vector<const BasePropertyArray*> hp = user_arrays(m.halfedge_property_container());
  const bool corner_data = !hp.empty() || !user_arrays(m.edge_property_container()).empty();
  reserve_huge(s.tris, m.n_faces());
  reserve_huge(s.source, m.n_faces());
  if (hp.empty()) {
    reserve_huge(s.points, m.positions().size());
    s.points.insert(s.points.end(), m.positions().begin(), m.positions().end());
  } else {
    // wedges: per vertex, its corners grouped by their values (in the order first met)
    std::vector<uint32_t> first_wedge(m.vertices_size() + 1, 0);
    std::vector<std::vector<uint32_t>> reps(m.vertices_size());  // representative corners
    std::vector<uint32_t> wedge_of_corner(m.halfedges_size(), ~0u);
    auto same = [&](uint32_t a, uint32_t b) {
      for (const BasePropertyArray* p : hp)
        if (!p->same_value(a, b)) return false;
      return true;
    };
    for (Face f : m.faces())
      for (Halfedge h : m.halfedges(f)) {
        auto& r = reps[m.to_vertex(h).idx()];
        uint32_t k = 0;
        while (k < r.size() && !same(r[k], h.idx())) ++k;
        if (k == r.size()) r.push_back(h.idx());
        wedge_of_corner[h.idx()] = k;
      }
    s.split.assign(m.vertices_size(), 0);
    for (uint32_t v = 0; v < m.vertices_size(); ++v) {
      first_wedge[v + 1] = first_wedge[v] + std::max<uint32_t>(1, uint32_t(reps[v].size()));
      s.split[v] = reps[v].size() > 1;
    }
    const uint32_t n = first_wedge.back();
    s.points.resize(n);
    s.vertex_of.resize(n);
    s.corner_of.assign(n, ~0u);
    for (uint32_t v = 0; v < m.vertices_size(); ++v)
      for (uint32_t w = first_wedge[v]; w < first_wedge[v + 1]; ++w) {
        s.points[w] = m.positions()[v];
        s.vertex_of[w] = v;
        if (w - first_wedge[v] < reps[v].size()) s.corner_of[w] = reps[v][w - first_wedge[v]];
      }
    for (uint32_t h = 0; h < wedge_of_corner.size(); ++h)
      if (wedge_of_corner[h] != ~0u)
        wedge_of_corner[h] += first_wedge[m.to_vertex(Halfedge(m.chunk_id(), h)).idx()];
    std::vector<uint32_t> corner, he;
    for (Face f : m.faces()) {
      corner.clear(), he.clear();
      for (Halfedge h : m.halfedges(f))
        corner.push_back(wedge_of_corner[h.idx()]), he.push_back(h.idx());
      for (size_t k = 1; k + 1 < corner.size(); ++k) {
        s.tris.push_back({corner[0], corner[k], corner[k + 1]});
        s.source.push_back(f.idx());
        s.tri_he.push_back({he[0], he[k], he[k + 1]});
        // sides ending at corners 0, k, k+1: from the last corner, from k-1, from k
        s.tri_sides.push_back(uint8_t((k + 2 == corner.size() ? 1 : 0) | (k == 1 ? 2 : 0) | 4));
      }
    }
    return s;
  }
  std::vector<uint32_t> corner, he;
  for (Face f : m.faces()) {
    corner.clear(), he.clear();
    for (Halfedge h : m.halfedges(f)) corner.push_back(m.to_vertex(h).idx()), he.push_back(h.idx());
    for (size_t k = 1; k + 1 < corner.size(); ++k) {
      s.tris.push_back({corner[0], corner[k], corner[k + 1]});
      s.source.push_back(f.idx());
      if (corner_data) {
        s.tri_he.push_back({he[0], he[k], he[k + 1]});
        s.tri_sides.push_back(uint8_t((k + 2 == corner.size() ? 1 : 0) | (k == 1 ? 2 : 0) | 4));
      }
    }
  }
  return s;
}

/// Per soup vertex: the lock of its mesh vertex (`per_vertex`), and 1 for a vertex on a seam of
/// its corner values (several wedges).
std::vector<uint8_t> soup_locks(const Soup& s, const std::vector<uint8_t>& per_vertex) {
  if (s.vertex_of.empty()) return per_vertex;
  std::vector<uint8_t> out(s.points.size());
  for (uint32_t w = 0; w < out.size(); ++w) {
    const uint32_t v = s.vertex_of[w];
    out[w] = std::max<uint8_t>(per_vertex[v], s.seam_vertex(v) ? 1 : 0);
  }
  return out;
}

/// Whether property `a` is one of the attributes the cost weighs (SimplifyOptions).
bool weighed(const BasePropertyArray& a, const SimplifyOptions& o) {
  if (a.float_components() == 0 || a.type() == PropertyType::Int || a.type() == PropertyType::Other)
    return false;
  return o.attributes.empty() ||
         std::find(o.attributes.begin(), o.attributes.end(), a.name()) != o.attributes.end();
}

/// The attributes the cost weighs, per soup vertex (SimplifyOptions::attribute_weight): the
/// weighed vertex properties of its vertex, then the weighed corner properties of its wedge
/// (zeros for a vertex no face uses). Empty with `dim` 0 when there is nothing to weigh.
std::vector<float> soup_attributes(const HalfedgeMesh& m, const Soup& s, const SimplifyOptions& o,
                                   uint32_t& dim) {
  dim = 0;
  std::vector<float> out;
  if (!(o.attribute_weight > 0)) return out;
  std::vector<const BasePropertyArray*> vp, hp;
  for (const BasePropertyArray* a : user_arrays(m.vertex_property_container()))
    if (weighed(*a, o)) vp.push_back(a), dim += a->float_components();
  for (const BasePropertyArray* a : user_arrays(m.halfedge_property_container()))
    if (weighed(*a, o)) hp.push_back(a), dim += a->float_components();
  if (dim == 0) return out;
  out.assign(size_t(dim) * s.points.size(), 0.0f);
  for (uint32_t w = 0; w < s.points.size(); ++w) {
    float* x = out.data() + size_t(dim) * w;
    for (const BasePropertyArray* a : vp) {
      a->to_floats(s.mesh_vertex(w), x);
      x += a->float_components();
    }
    const uint32_t c = s.corner_of.empty() ? ~0u : s.corner_of[w];
    for (const BasePropertyArray* a : hp) {
      if (c != ~0u) a->to_floats(c, x);
      x += a->float_components();
    }
  }
  return out;
}

/// Points `L` at the attributes the cost weighs (kept alive by the caller).
void weigh(qem::Limits& L, const std::vector<float>& attributes, uint32_t dim,
           const SimplifyOptions& o) {
  if (attributes.empty()) return;
  L.attributes = attributes.data();
  L.attribute_dim = dim;
  L.attribute_weight = o.attribute_weight;
}

/// The input points for the engine's fitting: the mesh's own positions when the soup's points
/// are them (no wedges), else none (the engine keeps a copy).
qem::InputPoints input_points(const Soup& s, const HalfedgeMesh& m) {
  if (s.vertex_of.empty()) return &m.positions();
  return nullptr;
}

/// Refuse a mesh whose faces use a vertex without a finite position (NaN or infinite: a
/// collapse cannot be costed or placed there, and the engine's frame is taken from the
/// positions): InvalidArgument naming the first such vertex, `where` saying which mesh.
void check_finite(const HalfedgeMesh& m, const std::string& where) {
  const auto& P = m.positions();
  for (Vertex v : m.vertices()) {
    const Vec3& p = P[v.idx()];
    if (std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.z())) continue;
    if (m.is_isolated(v)) continue;  // (unused: kept as it is, as every unused vertex)
    char buf[160];
    std::snprintf(buf, sizeof buf, "vertex %u has a non-finite position (%g %g %g)", v.idx(), p.x(),
                  p.y(), p.z());
    throw InvalidArgument("simplify: " + where + buf +
                          "; move the vertex or delete it (with its faces) first");
  }
}

/// The same for a chunk's mesh, the message naming the chunk.
void check_finite(const Chunk& c) {
  check_finite(c.mesh, "chunk " + std::to_string(c.id) + ", ");
}

/// Copy the user properties of `from` (kind container) to `to`, element map new -> old.
void copy_properties(const PropertyContainer& from, PropertyContainer& to,
                     const std::vector<uint32_t>& old_of_new) {
  for (const auto& a : from.arrays()) {
    if (a->name().compare(0, 3, "mp:") == 0) continue;
    auto b = to.add_like(*a);
    for (size_t i = 0; i < old_of_new.size(); ++i) b->copy_from(*a, old_of_new[i], i);
  }
}

/// The surviving triangles of `s` as polygons for build_from_polygons, soup vertices renumbered
/// by `new_of_soup`, with the triangle each polygon comes from.
void survivors(const Soup& s, const std::vector<uint8_t>& alive,
               const std::vector<uint32_t>& new_of_soup, std::vector<uint64_t>& offsets,
               std::vector<uint64_t>& indices, std::vector<uint32_t>& tri_of_face) {
  // (reserved first: grown one push at a time, the arrays of a big result were most of the
  // time of turning it back into a mesh)
  const size_t n = static_cast<size_t>(
      std::count_if(alive.begin(), alive.end(), [](uint8_t a) { return a != 0; }));
  offsets.clear();
  indices.clear();
  tri_of_face.clear();
  reserve_huge(offsets, n + 1);
  reserve_huge(indices, 3 * n);
  reserve_huge(tri_of_face, n);
  offsets.push_back(0);
  for (uint32_t t = 0; t < s.tris.size(); ++t) {
    if (!alive[t]) continue;
    for (uint32_t v : s.tris[t]) indices.push_back(new_of_soup[v]);
    offsets.push_back(indices.size());
    tri_of_face.push_back(t);
  }
}

/// Give the faces of `m` built from soup triangles (face i from triangle tri_of(i)) the corner
/// and edge values of `old`, the mesh the soup was made of: corner k of a face takes the values
/// of its soup vertex's wedge, the side ending at corner k those of the edge it comes from (if
/// it is a side of the old face; the first value met wins where several old edges became one).
template <class TriOf>
void carry_corners(const HalfedgeMesh& old, const Soup& s, HalfedgeMesh& m, TriOf tri_of) {
  if (!s.corners()) return;
  const auto hp = user_arrays(old.halfedge_property_container());
  const auto ep = user_arrays(old.edge_property_container());
  std::vector<std::shared_ptr<BasePropertyArray>> hdst, edst;
  for (const BasePropertyArray* a : hp)
    hdst.push_back(m.halfedge_property_container().add_like(*a));
  for (const BasePropertyArray* a : ep) edst.push_back(m.edge_property_container().add_like(*a));
  std::vector<uint8_t> edge_done(m.edges_size(), 0);
  for (Face f : m.faces()) {
    const uint32_t t = tri_of(f.idx());
    uint32_t k = 0;
    for (Halfedge h : m.halfedges(f)) {
      if (k >= 3) break;
      if (!hp.empty()) {
        const uint32_t from = s.corner_of.empty() ? s.tri_he[t][k] : s.corner_of[s.tris[t][k]];
        if (from != ~0u)
          for (size_t i = 0; i < hp.size(); ++i) hdst[i]->copy_from(*hp[i], from, h.idx());
      }
      const uint32_t e = h.idx() >> 1;
      if (!ep.empty() && (s.tri_sides[t] >> k & 1) && !edge_done[e]) {
        edge_done[e] = 1;
        for (size_t i = 0; i < ep.size(); ++i) edst[i]->copy_from(*ep[i], s.tri_he[t][k] >> 1, e);
      }
      ++k;
    }
  }
}

/// Build the simplified mesh: surviving vertices (and, if `keep_unreferenced`, those no
/// triangle used) in their old order, surviving triangles; every property carried (vertex and
/// face values of the survivors, corner and edge values as carry_corners() gives them).
/// @param keep_fans  per old vertex, or empty: never split these (seam vertices)
/// @param removed    if not null, counts the vertices no face used that were left out
HalfedgeMesh rebuild(const HalfedgeMesh& old, const Soup& s, const qem::Output& out,
                     const std::vector<uint8_t>& keep_fans, std::vector<uint32_t>* old_of_new_v,
                     BuildReport* report, bool keep_unreferenced, uint64_t* removed = nullptr) {
  std::vector<uint8_t> used(old.vertices_size(), 0);
  for (uint32_t t = 0; t < s.tris.size(); ++t)
    if (out.face_alive[t])
      for (uint32_t w : s.tris[t]) used[s.mesh_vertex(w)] = 1;
  std::vector<uint32_t> new_of_old(old.vertices_size(), ~0u), old_of_new;
  for (Vertex v : old.vertices()) {
    const bool isolated_before = old.is_isolated(v);
    if (isolated_before && !keep_unreferenced && !used[v.idx()]) {
      if (removed) ++*removed;
      continue;
    }
    if (used[v.idx()] || isolated_before) {
      new_of_old[v.idx()] = static_cast<uint32_t>(old_of_new.size());
      old_of_new.push_back(v.idx());
    }
  }
  HalfedgeMesh m(old.chunk_id());
  // (what the file said: a scan in doubles is written back in doubles; its comments, the
  // material names its faces' "material" property indexes, the attributes' types)
  m.set_precision(old.precision());
  m.metadata() = old.metadata();
  m.reserve(old_of_new.size(), 3 * s.tris.size() / 2, s.tris.size());
  // a vertex's point: the soup's (moved by the engine), from any of its wedges (locked if more
  // than one, so all the same)
  std::vector<uint32_t> soup_of_vertex(old.vertices_size(), ~0u);
  for (uint32_t w = 0; w < s.points.size(); ++w) {
    const uint32_t v = s.mesh_vertex(w);
    if (soup_of_vertex[v] == ~0u) soup_of_vertex[v] = w;
  }
  for (uint32_t o : old_of_new) m.add_vertex(s.points[soup_of_vertex[o]]);
  std::vector<uint32_t> new_of_soup(s.points.size(), ~0u);
  for (uint32_t w = 0; w < s.points.size(); ++w) new_of_soup[w] = new_of_old[s.mesh_vertex(w)];
  std::vector<uint64_t> offsets, indices;
  std::vector<uint32_t> tri_of_face;
  survivors(s, out.face_alive, new_of_soup, offsets, indices, tri_of_face);
  copy_properties(old.vertex_property_container(), m.vertex_property_container(), old_of_new);
  std::vector<uint8_t> keep;
  if (!keep_fans.empty()) {
    keep.resize(old_of_new.size());
    for (size_t i = 0; i < old_of_new.size(); ++i) keep[i] = keep_fans[old_of_new[i]];
  }
  std::vector<uint64_t> face_source;
  BuildReport r = m.build_from_polygons(offsets.data(), indices.data(), offsets.size() - 1,
                                        &face_source, keep.empty() ? nullptr : &keep);
  if (report) *report = r;
  std::vector<uint32_t> old_face(face_source.size());
  for (size_t i = 0; i < face_source.size(); ++i)
    old_face[i] = s.source[tri_of_face[face_source[i]]];
  copy_properties(old.face_property_container(), m.face_property_container(), old_face);
  carry_corners(old, s, m, [&](uint32_t f) { return tri_of_face[face_source[f]]; });
  // vertices added by a split (rare after simplification) map to their source copy
  if (old_of_new_v) {
    *old_of_new_v = old_of_new;
    if (m.vertices_size() > old_of_new.size()) old_of_new_v->resize(m.vertices_size(), ~0u);
  }
  return m;
}

/// Replace `mesh` by `result` (its simplification) keeping the user property arrays of `mesh`
/// as objects, with the result's values: a Python property object made before the run keeps
/// working on the simplified mesh.
void adopt_result(HalfedgeMesh& mesh, HalfedgeMesh&& result) {
  using Get = PropertyContainer& (HalfedgeMesh::*)();
  std::vector<std::vector<std::shared_ptr<BasePropertyArray>>> kept(4);
  const Get kinds[4] = {
      &HalfedgeMesh::vertex_property_container, &HalfedgeMesh::halfedge_property_container,
      &HalfedgeMesh::edge_property_container, &HalfedgeMesh::face_property_container};
  for (int k = 0; k < 4; ++k) {
    PropertyContainer& from = (mesh.*kinds[k])();
    PropertyContainer& to = (result.*kinds[k])();
    for (const auto& a : from.arrays()) {
      if (a->name().compare(0, 3, "mp:") == 0) continue;
      auto b = to.find(a->name());
      if (!b || b->type_info() != a->type_info()) continue;
      a->swap_values(*b);
      to.replace(a);  // the old object, now holding the result's values
    }
  }
  mesh = std::move(result);
  // (the move detached what the mesh held before: the kept objects are its arrays again)
  for (int k = 0; k < 4; ++k)
    for (const auto& a : (mesh.*kinds[k])().arrays()) a->set_attached(true);
}

}  // namespace

SimplifyCost parse_simplify_cost(const std::string& name) {
  if (name == "volume") return SimplifyCost::kVolume;
  if (name == "quadric") return SimplifyCost::kQuadric;
  throw InvalidArgument("simplify: the cost is 'volume' or 'quadric', not '" + name + "'");
}

SimplifyResult simplify(HalfedgeMesh& mesh, const std::vector<uint8_t>* movable,
                        const SimplifyOptions& opt) {
  const auto t0 = Clock::now();
  check_options(opt);
  if (opt.keep_levels)
    throw InvalidArgument(
        "simplify: keep_levels keeps the passes' chunks in a store; this mesh is in memory "
        "(import it into a store first)");
  if (mesh.has_garbage()) mesh.garbage_collection();
  if (movable && movable->size() != mesh.vertices_size())
    throw InvalidArgument("simplify: the selection has " + std::to_string(movable->size()) +
                          " entries for " + std::to_string(mesh.vertices_size()) + " vertices");
  SimplifyResult res;
  res.faces_before = mesh.n_faces();
  res.vertices_before = mesh.n_vertices();
  check_finite(mesh, "");
  Soup s = soup_of(mesh);
  std::vector<uint8_t> locked(mesh.vertices_size(), 0);
  for (Vertex v : mesh.vertices()) {
    if (movable && !(*movable)[v.idx()]) locked[v.idx()] = 1;
    if (opt.lock_boundary && mesh.is_boundary(v)) locked[v.idx()] = 1;
  }
  locked = soup_locks(s, locked);
  qem::Limits L = limits_of(opt);
  uint32_t attribute_dim = 0;
  const std::vector<float> attributes = soup_attributes(mesh, s, opt, attribute_dim);
  weigh(L, attributes, attribute_dim, opt);
  // (the faces as the user sees them: a polygon counts once, though the engine fans it)
  const Target want = target_of(opt, mesh.n_faces(), mesh.n_vertices());
  const uint64_t unreferenced =
      opt.keep_unreferenced && want.vertices ? unreferenced_vertices(mesh) : 0;
  check_room(want, unreferenced, mesh.n_vertices());
  aim(L, want, unreferenced);
  res.target_faces = L.target_faces;
  res.target_vertices = want.vertices;
  if (opt.progress && !opt.progress(0.0)) throw Cancelled();
  bool cancelled = false;
  const uint64_t start_faces = s.tris.size();
  const uint64_t goal_faces = faces_for(want, start_faces, mesh.n_vertices());
  uint64_t polls = 0;
  qem::Output out = qem::simplify(
      s.points, s.tris, locked, L, false,
      [&] {
        if (!opt.progress) return false;
        (void)++polls;
        cancelled =
            !opt.progress(0.9 * std::min(1.0, double(polls * 4096) /
                                                  std::max<double>(1, start_faces - goal_faces)));
        return cancelled;
      },
      input_points(s, mesh));
  if (cancelled) throw Cancelled();
  BuildReport br;
  HalfedgeMesh result =
      rebuild(mesh, s, out, {}, nullptr, &br, opt.keep_unreferenced, &res.unreferenced_removed);
  adopt_result(mesh, std::move(result));
  res.faces_after = mesh.n_faces();
  res.vertices_after = mesh.n_vertices();
  res.collapses = out.collapses;
  res.max_error = out.max_error;
  res.seconds = since(t0);
  SimplifyPass p;
  p.chunks = 1;
  p.faces_before = res.faces_before;
  p.faces_after = res.faces_after;
  p.error_limit = opt.max_error;
  p.seconds = res.seconds;
  res.passes.push_back(p);
  if (opt.progress) opt.progress(1.0);
  return res;
}

// ------------------------------------------------------------------ chunked

namespace {

/// A temporary vertex property marking the vertices the user's selection does not let move,
/// so that the lock survives regrouping (removed at the end).
constexpr const char* kLockProperty = "meshpipe:simplify_locked";

/// Per chunk: locked vertices (seam copies, not movable, locked boundary) and seam flags.
std::vector<uint8_t> chunk_locks(const Chunk& ch, const Selection* movable, bool lock_boundary,
                                 std::vector<uint8_t>* seam_out) {
  const HalfedgeMesh& m = ch.mesh;
  std::vector<uint8_t> locked(m.vertices_size(), 0), seam(m.vertices_size(), 0);
  const SeamTable& s = ch.seams;
  for (size_t i = 0; i < s.n_seam_vertices(); ++i)
    if (s.copy_offsets[i + 1] > s.copy_offsets[i]) seam[s.vertex_local[i]] = 1;
  if (movable) {
    const std::vector<uint8_t> mk = movable->bits().to_mask(ch.id);
    for (Vertex v : m.vertices())
      if (!mk[v.idx()]) locked[v.idx()] = 1;
  }
  // user locks carried through regrouping passes as a temporary property
  if (auto p = m.get_vertex_property<int>(kLockProperty))
    for (Vertex v : m.vertices())
      if (p[v]) locked[v.idx()] = 1;
  if (lock_boundary)
    for (Vertex v : m.vertices())
      if (m.is_boundary(v)) locked[v.idx()] = 1;
  for (size_t i = 0; i < seam.size(); ++i)
    if (seam[i]) locked[i] = 2;  // locked, and on a seam (see qem::simplify)
  if (seam_out) *seam_out = std::move(seam);
  return locked;
}

/// Simplify one chunk in place to `target` faces / `max_error`; returns the engine output
/// (for its curve and steps when `record`) and, if `apply`, replaces the chunk's mesh.
/// `replay`: the steps of a recorded run on this chunk as it is, redone instead of a new run.
/// `removed`: if not null, counts the vertices no face used that the rebuilt chunk left out.
qem::Output simplify_chunk(Chunk& ch, const Selection* movable, const SimplifyOptions& opt,
                           const Target& target, double max_error, bool record, bool apply,
                           const std::vector<qem::Step>* replay = nullptr,
                           std::atomic<uint64_t>* removed = nullptr) {
  check_finite(ch);
  std::vector<uint8_t> seam;
  std::vector<uint8_t> locked = chunk_locks(ch, movable, opt.lock_boundary, &seam);
  Soup s = soup_of(ch.mesh);
  locked = soup_locks(s, locked);
  qem::Limits L = limits_of(opt);
  aim(L, target, target.vertices && opt.keep_unreferenced ? unreferenced_vertices(ch.mesh) : 0);
  L.max_error = max_error;
  if (!apply) L.fit_iterations = 0;  // an error curve only
  uint32_t attribute_dim = 0;
  const std::vector<float> attributes = soup_attributes(ch.mesh, s, opt, attribute_dim);
  weigh(L, attributes, attribute_dim, opt);
  const qem::InputPoints input = input_points(s, ch.mesh);
  qem::Output out = replay ? qem::replay(s.points, s.tris, locked, L, *replay, input)
                           : qem::simplify(s.points, s.tris, locked, L, record, {}, input);
  if (apply) {
    std::vector<uint32_t> old_of_new;
    uint64_t dropped = 0;
    HalfedgeMesh m =
        rebuild(ch.mesh, s, out, seam, &old_of_new, nullptr, opt.keep_unreferenced, &dropped);
    if (removed) *removed += dropped;
    std::vector<uint64_t> ids(m.vertices_size());
    for (size_t i = 0; i < ids.size(); ++i)
      ids[i] = old_of_new[i] != ~0u ? ch.global_ids[old_of_new[i]]
                                    : local_global_id(ch.id, static_cast<uint32_t>(i));
    // The seam vertices are locked, so they survive, renumbered; the border halfedges get new
    // indices that only the rematch after the pass knows. Until then the table lists the seam
    // vertices alone, so that the chunk stays consistent if it is written back meanwhile.
    // (a seam copy no face of this chunk uses any more goes; the rematch finds it elsewhere)
    std::vector<uint32_t> new_of_old(ch.mesh.vertices_size(), Handle::kInvalidIndex);
    for (uint32_t i = 0; i < old_of_new.size(); ++i)
      if (old_of_new[i] != ~0u) new_of_old[old_of_new[i]] = i;
    const SeamTable& was = ch.seams;
    SeamTable now;
    for (size_t i = 0; i < was.n_seam_vertices(); ++i) {
      const uint32_t l = new_of_old[was.vertex_local[i]];
      if (l != Handle::kInvalidIndex) now.append_vertex(l, was, i);
    }
    ch.seams = std::move(now);
    ch.mesh = std::move(m);
    ch.global_ids = std::move(ids);
  }
  return out;
}

/// What a changed chunk gives the rematching. Seam vertices are locked, so the vertices that
/// may be shared are those with seam ids: every global id the chunk's current (old) table
/// lists.
SeamRecords seam_records_of(const Chunk& ch) {
  std::vector<uint64_t> ids = ch.seams.vertex_global;
  std::sort(ids.begin(), ids.end());
  return collect_seam_records(
      ch, [&](uint32_t l) { return std::binary_search(ids.begin(), ids.end(), ch.global_ids[l]); });
}

/// After chunks changed: rematch the seam tables and recount. `collected`: every chunk's
/// seam_records_of(), if the caller took them while it had the chunk in hand (the chunks are
/// then read once here, not twice; their decoding and eviction is what fragments the heap).
void rematch(ChunkedMesh& mesh, std::vector<SeamRecords>* collected = nullptr) {
  const uint32_t L = static_cast<uint32_t>(mesh.n_chunks());
  std::vector<SeamRecords> records;
  if (collected && collected->size() == L) {
    records = std::move(*collected);
  } else {
    records.resize(L);
    mesh.for_each_chunk([&](const Chunk& ch) { records[ch.id] = seam_records_of(ch); });
  }
  SeamMatchStats st;
  std::vector<SeamTable> seams = match_seams(records, &st);
  std::atomic<uint64_t> nv{0}, nf{0}, ne{0}, nb{0};
  mesh.for_each_chunk([&](const Chunk& ro) {
    auto pin = mesh.pin(ro.id);
    Chunk& ch = pin.mutable_chunk();
    ch.seams = std::move(seams[ro.id]);
    const HalfedgeMesh& m = ch.mesh;
    uint64_t v = 0, e = 0, b = 0;
    for (Vertex x : m.vertices()) v += ch.owns(x);
    for (Edge x : m.edges()) {
      const uint32_t h0 = x.idx() << 1;
      int64_t bb = ch.seams.find_border(h0);
      if (bb < 0) bb = ch.seams.find_border(h0 | 1u);
      if (bb >= 0) {
        e += ch.seams.twin_chunk[bb] > ch.id;
      } else {
        ++e;
        b += m.is_boundary(x);
      }
    }
    nv += v, ne += e, nb += b, nf += m.n_faces();
  });
  mesh.connectivity_changed();
  mesh.set_counts(nv, nf, ne, nb, st.seam_vertices);
}

/// Copy the members' user properties of one element kind into `to`: new element i comes from
/// element src_of(i) = (member, index). `skip` names a property left out (or null).
template <class Container, class SrcOf>
void copy_member_properties(const std::vector<const Chunk*>& ms, Container container,
                            PropertyContainer& to, size_t n, SrcOf src_of,
                            const char* skip = nullptr) {
  for (const auto& a : container(ms[0]->mesh).arrays()) {
    if (a->name().compare(0, 3, "mp:") == 0 || (skip && a->name() == skip)) continue;
    auto dst = to.add_like(*a);
    std::vector<std::shared_ptr<BasePropertyArray>> src(ms.size());
    for (uint32_t k = 0; k < ms.size(); ++k) src[k] = container(ms[k]->mesh).find(a->name());
    for (uint32_t i = 0; i < n; ++i) {
      const auto [k, e] = src_of(i);
      if (src[k]) dst->copy_from(*src[k], e, i);
    }
  }
}
/// The corner (halfedge) and edge values of the members' faces for the faces of `m`: face i
/// of `m` is member face src_of(i) = (member, face), its corners in the same order. An edge
/// takes the values of the first member edge met.
template <class SrcOf>
void copy_member_corners(const std::vector<const Chunk*>& ms, HalfedgeMesh& m, SrcOf src_of) {
  const auto hp = user_arrays(ms[0]->mesh.halfedge_property_container());
  const auto ep = user_arrays(ms[0]->mesh.edge_property_container());
  if (hp.empty() && ep.empty()) return;
  struct Pair {
    std::shared_ptr<BasePropertyArray> dst;
    std::vector<std::shared_ptr<BasePropertyArray>> src;  // per member (may be null)
  };
  auto pairs = [&](const std::vector<const BasePropertyArray*>& first, bool edges) {
    std::vector<Pair> out;
    for (const BasePropertyArray* a : first) {
      Pair p;
      p.dst = edges ? m.edge_property_container().add_like(*a)
                    : m.halfedge_property_container().add_like(*a);
      for (const Chunk* c : ms)
        p.src.push_back(edges ? c->mesh.edge_property_container().find(a->name())
                              : c->mesh.halfedge_property_container().find(a->name()));
      out.push_back(std::move(p));
    }
    return out;
  };
  std::vector<Pair> H = pairs(hp, false), E = pairs(ep, true);
  std::vector<uint8_t> edge_done(m.edges_size(), 0);
  for (Face f : m.faces()) {
    const auto [k, sf] = src_of(f.idx());
    const HalfedgeMesh& src = ms[k]->mesh;
    Halfedge a = src.halfedge(Face(src.chunk_id(), sf));
    for (Halfedge h : m.halfedges(f)) {
      for (Pair& p : H)
        if (p.src[k]) p.dst->copy_from(*p.src[k], a.idx(), h.idx());
      const uint32_t e = h.idx() >> 1;
      if (!edge_done[e]) {
        edge_done[e] = 1;
        for (Pair& p : E)
          if (p.src[k]) p.dst->copy_from(*p.src[k], a.idx() >> 1, e);
      }
      a = src.next_halfedge(a);
    }
  }
}

const PropertyContainer& vertex_props(const HalfedgeMesh& m) {
  return m.vertex_property_container();
}
const PropertyContainer& face_props(const HalfedgeMesh& m) {
  return m.face_property_container();
}

/// What a merged chunk says of its file: the precision positions are written back in (double
/// if any member's were), and the members' metadata (the same in every chunk of a store: its
/// comments, material names, attribute types).
void take_members_file_data(const std::vector<const Chunk*>& ms, HalfedgeMesh& m) {
  Precision p = Precision::Float32;
  for (const Chunk* c : ms)
    if (c->mesh.precision() == Precision::Float64) p = Precision::Float64;
  m.set_precision(p);
  if (!ms.empty()) m.metadata() = ms.front()->mesh.metadata();
}

/// Merge chunks [lo, hi) into chunk `id`: vertices united by global id, faces and vertex/face
/// properties carried; vertices with copies outside the group get a provisional seam entry
/// (no copies listed) so that rematch() knows they may be shared.
Chunk merge_group(const std::vector<const Chunk*>& ms, uint32_t id, uint32_t lo, uint32_t hi) {
  Chunk out(id);
  HalfedgeMesh& m = out.mesh;
  take_members_file_data(ms, m);
  std::unordered_map<uint64_t, uint32_t> index;
  std::vector<std::pair<uint32_t, uint32_t>> vsrc;  // (member, local)
  std::vector<uint8_t> outside;
  size_t nv = 0, nf = 0;
  for (const Chunk* c : ms) nv += c->mesh.n_vertices(), nf += c->mesh.n_faces();
  index.reserve(nv);
  std::vector<std::vector<uint32_t>> local_new(ms.size());
  for (uint32_t k = 0; k < ms.size(); ++k) {
    const Chunk& c = *ms[k];
    local_new[k].assign(c.mesh.vertices_size(), ~0u);
    for (Vertex v : c.mesh.vertices()) {
      const uint64_t g = c.global_ids[v.idx()];
      auto [it, fresh] = index.emplace(g, static_cast<uint32_t>(vsrc.size()));
      if (fresh) {
        vsrc.emplace_back(k, v.idx());
        outside.push_back(0);
        m.add_vertex(c.mesh.position(v));
        out.global_ids.push_back(g);
      }
      local_new[k][v.idx()] = it->second;
    }
    const SeamTable& s = c.seams;
    for (size_t i = 0; i < s.n_seam_vertices(); ++i)
      for (uint32_t q = s.copy_offsets[i]; q < s.copy_offsets[i + 1]; ++q)
        if (s.copy_chunks[q] < lo || s.copy_chunks[q] >= hi)
          outside[local_new[k][s.vertex_local[i]]] = 1;
  }
  // vertex properties, from the copy each vertex was first seen in
  copy_member_properties(ms, vertex_props, m.vertex_property_container(), vsrc.size(),
                         [&](uint32_t i) { return vsrc[i]; });
  std::vector<uint64_t> offsets{0}, indices;
  std::vector<std::pair<uint32_t, uint32_t>> fsrc;
  offsets.reserve(nf + 1);
  for (uint32_t k = 0; k < ms.size(); ++k)
    for (Face f : ms[k]->mesh.faces()) {
      for (Vertex v : ms[k]->mesh.vertices(f)) indices.push_back(local_new[k][v.idx()]);
      offsets.push_back(indices.size());
      fsrc.emplace_back(k, f.idx());
    }
  std::vector<uint64_t> face_source;
  m.build_from_polygons(offsets.data(), indices.data(), offsets.size() - 1, &face_source, &outside);
  copy_member_properties(ms, face_props, m.face_property_container(), face_source.size(),
                         [&](uint32_t i) { return fsrc[face_source[i]]; });
  copy_member_corners(ms, m, [&](uint32_t i) { return fsrc[face_source[i]]; });
  for (uint32_t i = static_cast<uint32_t>(out.global_ids.size()); i < m.vertices_size(); ++i)
    out.global_ids.push_back(local_global_id(id, i));  // split copies (rare)
  for (uint32_t i = 0; i < outside.size(); ++i)
    if (outside[i]) {
      out.seams.vertex_local.push_back(i);
      out.seams.vertex_global.push_back(out.global_ids[i]);
      out.seams.vertex_owner.push_back(id);
      out.seams.copy_offsets.push_back(0);
    }
  return out;
}

/// The whole mesh as one chunk, simplified to `goal` straight from its chunks' faces: copies
/// welded by global id (in global id order, which is the input's order for an imported store),
/// only the result built as a mesh. Vertex and face properties come from the first copy and
/// the source face; user locks from the temporary lock property.
Chunk simplify_merged(const std::vector<const Chunk*>& ms, uint32_t id, const SimplifyOptions& opt,
                      const Target& goal, SimplifyResult& res) {
  if (!user_arrays(ms[0]->mesh.halfedge_property_container()).empty() ||
      !user_arrays(ms[0]->mesh.edge_property_container()).empty()) {
    // Corner and edge values need the members' faces as a mesh (wedges, edges): merged first,
    // then simplified as one chunk (no seams are left).
    for (const Chunk* c : ms) check_finite(*c);
    Chunk merged = merge_group(ms, id, 0, static_cast<uint32_t>(ms.size()));
    std::atomic<uint64_t> removed{0};
    qem::Output o =
        simplify_chunk(merged, nullptr, opt, goal, opt.max_error, false, true, nullptr, &removed);
    res.collapses += o.collapses;
    res.max_error = std::max(res.max_error, o.max_error);
    res.unreferenced_removed += removed;
    return merged;
  }
  struct Ref {
    uint64_t g;
    uint32_t k, l;
    bool operator<(const Ref& o) const { return std::tie(g, k, l) < std::tie(o.g, o.k, o.l); }
  };
  for (const Chunk* c : ms) check_finite(*c);
  std::vector<Ref> refs;
  size_t copies = 0;
  for (const Chunk* c : ms) copies += c->mesh.n_vertices();
  reserve_huge(refs, copies);
  for (uint32_t k = 0; k < ms.size(); ++k)
    for (Vertex v : ms[k]->mesh.vertices())
      refs.push_back({ms[k]->global_ids[v.idx()], k, v.idx()});
  tbb::parallel_sort(refs.begin(), refs.end());
  std::vector<std::vector<uint32_t>> local_new(ms.size());
  std::vector<VertexProperty<int>> lock_props(ms.size());
  for (uint32_t k = 0; k < ms.size(); ++k) {
    local_new[k].assign(ms[k]->mesh.vertices_size(), ~0u);
    lock_props[k] = ms[k]->mesh.get_vertex_property<int>(kLockProperty);
  }
  Soup s;
  std::vector<std::pair<uint32_t, uint32_t>> vsrc;  // (member, local) of each vertex
  std::vector<uint64_t> gids;
  std::vector<uint8_t> locked, isolated;
  reserve_huge(vsrc, copies);  // (at most one vertex per copy)
  reserve_huge(s.points, copies);
  reserve_huge(gids, copies);
  locked.reserve(copies);
  isolated.reserve(copies);
  for (size_t i = 0; i < refs.size(); ++i) {
    const Ref& r = refs[i];
    const HalfedgeMesh& m = ms[r.k]->mesh;
    const Vertex v = m.vertex_handle(r.l);
    if (i == 0 || r.g != refs[i - 1].g) {
      vsrc.emplace_back(r.k, r.l);
      gids.push_back(r.g);
      s.points.push_back(m.position(v));
      locked.push_back(0);
      isolated.push_back(m.is_isolated(v));
    }
    const uint32_t n = static_cast<uint32_t>(vsrc.size() - 1);
    local_new[r.k][r.l] = n;
    if (lock_props[r.k] && lock_props[r.k][v]) locked[n] = 1;
  }
  // the members' triangles, in member order, each member filling its own range in parallel
  std::vector<std::pair<uint32_t, uint32_t>> fsrc;  // (member, face) of each triangle
  std::vector<size_t> tri_first(ms.size() + 1, 0);
  tbb::parallel_for(size_t(0), ms.size(), [&](size_t k) {
    size_t n = 0;
    for (Face f : ms[k]->mesh.faces()) n += ms[k]->mesh.valence(f) - 2;
    tri_first[k + 1] = n;
  });
  for (size_t k = 0; k < ms.size(); ++k) tri_first[k + 1] += tri_first[k];
  reserve_huge(s.tris, tri_first.back());
  s.tris.resize(tri_first.back());
  fsrc.resize(tri_first.back());
  tbb::parallel_for(size_t(0), ms.size(), [&](size_t k) {
    std::vector<uint32_t> corner;
    size_t i = tri_first[k];
    for (Face f : ms[k]->mesh.faces()) {
      corner.clear();
      for (Vertex v : ms[k]->mesh.vertices(f)) corner.push_back(local_new[k][v.idx()]);
      for (size_t j = 1; j + 1 < corner.size(); ++j, ++i) {
        s.tris[i] = {corner[0], corner[j], corner[j + 1]};
        fsrc[i] = {uint32_t(k), f.idx()};
      }
    }
  });
  qem::Limits L = limits_of(opt);
  aim(L, goal,
      opt.keep_unreferenced ? uint64_t(std::count(isolated.begin(), isolated.end(), uint8_t(1)))
                            : 0);
  L.lock_boundary = opt.lock_boundary;
  // the weighed attributes: the members' vertex values (this path has no corner values)
  uint32_t attribute_dim = 0;
  std::vector<float> attributes;
  if (opt.attribute_weight > 0) {
    std::vector<const BasePropertyArray*> first;
    for (const BasePropertyArray* a : user_arrays(ms[0]->mesh.vertex_property_container()))
      if (weighed(*a, opt) && a->name() != kLockProperty)
        first.push_back(a), attribute_dim += a->float_components();
    if (attribute_dim > 0) {
      attributes.assign(size_t(attribute_dim) * vsrc.size(), 0.0f);
      for (size_t i = 0; i < vsrc.size(); ++i) {
        float* x = attributes.data() + size_t(attribute_dim) * i;
        const PropertyContainer& pc = ms[vsrc[i].first]->mesh.vertex_property_container();
        for (const BasePropertyArray* a : first) {
          if (auto b = pc.find(a->name())) b->to_floats(vsrc[i].second, x);
          x += a->float_components();
        }
      }
    }
  }
  weigh(L, attributes, attribute_dim, opt);
  qem::Output o = qem::simplify(s.points, s.tris, locked, L, false);
  res.collapses += o.collapses;
  res.max_error = std::max(res.max_error, o.max_error);
  // the result: surviving vertices (and isolated ones) in order, surviving triangles
  std::vector<uint8_t> used(vsrc.size(), 0);
  for (size_t t = 0; t < s.tris.size(); ++t)
    if (o.face_alive[t])
      for (uint32_t v : s.tris[t]) used[v] = 1;
  Chunk out(id);
  HalfedgeMesh& m = out.mesh;
  take_members_file_data(ms, m);
  std::vector<uint32_t> new_of_old(vsrc.size(), ~0u), old_of_new;
  for (uint32_t v = 0; v < vsrc.size(); ++v) {
    if (isolated[v] && !opt.keep_unreferenced && !used[v]) {
      ++res.unreferenced_removed;
      continue;
    }
    if (used[v] || isolated[v]) {
      new_of_old[v] = static_cast<uint32_t>(old_of_new.size());
      old_of_new.push_back(v);
    }
  }
  for (uint32_t v : old_of_new) {
    m.add_vertex(s.points[v]);
    out.global_ids.push_back(gids[v]);
  }
  copy_member_properties(
      ms, vertex_props, m.vertex_property_container(), old_of_new.size(),
      [&](uint32_t i) { return vsrc[old_of_new[i]]; }, kLockProperty);
  if (lock_props[0]) {  // the lock rides on to the next operation's end (removed there)
    auto p = m.vertex_property<int>(kLockProperty, 0);
    for (uint32_t i = 0; i < old_of_new.size(); ++i) p[m.vertex_handle(i)] = locked[old_of_new[i]];
  }
  std::vector<uint64_t> offsets, indices;
  std::vector<uint32_t> tri_of_face;
  survivors(s, o.face_alive, new_of_old, offsets, indices, tri_of_face);
  std::vector<uint64_t> face_source;
  m.build_from_polygons(offsets.data(), indices.data(), offsets.size() - 1, &face_source);
  copy_member_properties(ms, face_props, m.face_property_container(), face_source.size(),
                         [&](uint32_t i) { return fsrc[tri_of_face[face_source[i]]]; });
  for (uint32_t i = static_cast<uint32_t>(out.global_ids.size()); i < m.vertices_size(); ++i)
    out.global_ids.push_back(local_global_id(id, i));  // split copies (rare)
  return out;
}

/// Groups for the next pass: merge sibling leaves of the partition tree (a node whose children
/// are both leaves becomes a leaf), and further up, the largest subtrees whose chunks hold at
/// most `cap` faces together (`faces`: each chunk's); without a tree, consecutive pairs.
/// Returns the offsets and the new tree.
std::vector<uint32_t> plan_groups(const std::vector<PartitionNode>& tree, uint32_t n,
                                  std::vector<PartitionNode>* next_tree,
                                  const std::vector<uint64_t>& faces, uint64_t cap) {
  std::vector<uint32_t> first{0};
  next_tree->clear();
  bool ok = !tree.empty();
  std::vector<std::pair<uint32_t, uint32_t>> leaves;  // chunk range of each new leaf, DFS order
  if (ok) {
    // each node's chunks, if a run [lo, hi) (as the DFS order of a valid tree has them), and
    // their faces
    struct Span {
      int64_t lo = -1, hi = -1;
      uint64_t faces = 0;
    };
    std::vector<Span> span(tree.size());
    std::function<Span(int32_t)> measure = [&](int32_t id) -> Span {
      const PartitionNode& nd = tree[id];
      Span sp;
      if (nd.chunk >= 0) {
        sp = {nd.chunk, int64_t(nd.chunk) + 1,
              size_t(nd.chunk) < faces.size() ? faces[size_t(nd.chunk)] : ~uint64_t(0) / 4};
      } else {
        const Span l = measure(nd.left), r = measure(nd.right);
        if (l.lo >= 0 && r.lo >= 0 && l.hi == r.lo) sp = {l.lo, r.hi, l.faces + r.faces};
      }
      return span[size_t(id)] = sp;
    };
    measure(0);
    // copy the tree, collapsing every node whose two children are leaves, or whose chunks
    // fit the cap together (the largest such, from the root down)
    std::function<int32_t(int32_t)> walk = [&](int32_t id) -> int32_t {
      const PartitionNode& nd = tree[id];
      const int32_t me = static_cast<int32_t>(next_tree->size());
      next_tree->push_back(nd);
      if (nd.chunk >= 0) {
        (*next_tree)[me].chunk = static_cast<int32_t>(leaves.size());
        leaves.push_back({uint32_t(nd.chunk), uint32_t(nd.chunk) + 1});
        return me;
      }
      const Span& sp = span[size_t(id)];
      if (sp.lo >= 0 && sp.faces <= cap) {
        PartitionNode leaf;
        leaf.chunk = static_cast<int32_t>(leaves.size());
        (*next_tree)[me] = leaf;
        leaves.push_back({uint32_t(sp.lo), uint32_t(sp.hi)});
        return me;
      }
      const PartitionNode &l = tree[nd.left], &r = tree[nd.right];
      if (l.chunk >= 0 && r.chunk >= 0 && r.chunk == l.chunk + 1) {
        PartitionNode leaf;
        leaf.chunk = static_cast<int32_t>(leaves.size());
        (*next_tree)[me] = leaf;
        leaves.push_back({uint32_t(l.chunk), uint32_t(r.chunk) + 1});
        return me;
      }
      const int32_t a = walk(nd.left);
      const int32_t b = walk(nd.right);
      (*next_tree)[me].left = a;
      (*next_tree)[me].right = b;
      return me;
    };
    walk(0);
    for (size_t i = 0; i < leaves.size(); ++i)
      if (leaves[i].first != (i ? leaves[i - 1].second : 0)) ok = false;
    if (ok && !leaves.empty() && leaves.back().second != n) ok = false;
  }
  if (!ok) {
    next_tree->clear();
    for (uint32_t c = 2; c < n; c += 2) first.push_back(c);
    first.push_back(n);
    return first;
  }
  for (auto& l : leaves) first.push_back(l.second);
  return first;
}

/// Working memory of simplifying one chunk, per face (its mesh decoded, the triangle soup, the
/// engine's quadrics, lists and candidates, the rebuilt mesh), rounded up.
constexpr uint64_t kWorkBytesPerFace = 1024;

/// Memory of a recorded run's steps, per face of the chunk (a step per collapse, about one
/// collapse per two faces), rounded up.
constexpr double kStepBytesPerFace = 24;

/// Up to this many chunks in a pass, the error curves of all of them are recorded; beyond, of
/// an even sample of kCurveSample chunks (a curve run costs about as much as the chunk's own
/// run, so a pass over many chunks costs little more than one run of each).
constexpr uint32_t kCurveChunks = 64, kCurveSample = 16;

/// One pass over all chunks: error curves, the global budget, apply. Returns the pass.
/// `final_aim`: the pass aims at the run's goal (else at a stop on the way, which a later pass
/// trims exactly: a sample of curves is enough).
/// `aim_at.faces`: the faces the pass aims at; `aim_at.vertices`, if set: the vertex target, used
/// when there is one chunk (it is the whole mesh then).
SimplifyPass chunk_pass(ChunkedMesh& mesh, const Selection* movable, const SimplifyOptions& opt,
                        const Target& aim_at, bool final_aim, SimplifyResult& res,
                        const ProgressFn& progress, std::vector<double>& chunk_error,
                        std::vector<uint64_t>& chunk_faces) {
  chunk_error.assign(mesh.n_chunks(), 0.0);
  chunk_faces.assign(mesh.n_chunks(), 0);
  const uint64_t goal = aim_at.faces;
  const auto pt = Clock::now();
  SimplifyPass pass;
  const uint32_t L = static_cast<uint32_t>(mesh.n_chunks());
  pass.chunks = L;
  pass.faces_before = mesh.n_faces();
  std::atomic<uint64_t> removed{0};  // vertices no face used, left out of the rebuilt chunks
  struct Count {                     // (into the result however the pass returns)
    std::atomic<uint64_t>& n;
    SimplifyResult& res;
    ~Count() { res.unreferenced_removed += n; }
  } count{removed, res};
  if (L == 1) {  // one chunk, no seams: straight to the goal
    mesh.for_each_chunk_mut(
        [&](Chunk& ch) {
          qem::Output o = simplify_chunk(ch, movable, opt, aim_at, opt.max_error, false, true,
                                         nullptr, &removed);
          res.collapses += o.collapses;
          res.max_error = std::max(res.max_error, o.max_error);
          chunk_error[ch.id] = o.max_error;
          chunk_faces[ch.id] = ch.mesh.n_faces();
        },
        progress, mesh.largest_chunk_faces() * kChunkWorkBytesPerFace);
    rematch(mesh);
    pass.faces_after = mesh.n_faces();
    pass.error_limit = opt.max_error;
    pass.seconds = since(pt);
    return pass;
  }
  std::vector<qem::Curve> curves(L);
  std::vector<uint64_t> before(L);
  const double frac = pass.faces_before ? double(goal) / double(pass.faces_before) : 1.0;
  ProgressFn p1, p2;
  if (progress) {
    p1 = [&](double f) { return progress(0.3 * f); };
    p2 = [&](double f) { return progress(0.3 + 0.7 * f); };
  }
  // Error curves: of every chunk when there are few, else of an even sample of them (whose
  // faces stand for all), so that a pass over thousands of chunks simplifies each chunk once.
  std::vector<uint32_t> sample;
  const bool sampled = L > kCurveChunks || (!final_aim && L > kCurveSample);
  for (uint32_t c = 0; c < L; c += sampled ? (L + kCurveSample - 1) / kCurveSample : 1)
    sample.push_back(c);
  // The curve runs' steps are kept (about kStepBytesPerFace) where they fit a quarter of the
  // budget: the chunk's own run then redoes them up to its stop instead of running again.
  const uint64_t budget = mesh.is_store() ? mesh.memory_budget().total() : 0;
  const bool keep_steps =
      budget == 0 || double(pass.faces_before) / L * double(sample.size()) * kStepBytesPerFace <=
                         double(budget) * MemoryBudget::kCacheCeiling / 4;
  const uint64_t task_bytes = mesh.largest_chunk_faces() * kChunkWorkBytesPerFace;
  std::vector<std::vector<qem::Step>> steps(L);
  std::atomic<uint64_t> sample_faces{0};
  ParallelOptions curve_run;
  curve_run.task_bytes = task_bytes;
  run_parallel(
      mesh.is_store() ? &mesh.memory_budget() : nullptr, "simplify: error curves",
      static_cast<uint32_t>(sample.size()),
      [&](uint32_t i) {
        const uint32_t c = sample[i];
        Chunk copy = *mesh.pin(c);  // the curve run must not change the chunk
        before[c] = copy.mesh.n_faces();
        sample_faces += before[c];
        const uint64_t floor = uint64_t(double(before[c]) * frac / 8);
        qem::Output o = simplify_chunk(copy, movable, opt, {floor, 0}, opt.max_error, true, false);
        curves[c] = std::move(o.curve);
        if (keep_steps) steps[c] = std::move(o.steps);
      },
      curve_run);
  if (progress && !progress(0.3)) throw Cancelled();
  (void)p1;
  const double scale_up =
      sampled && sample_faces > 0 ? double(pass.faces_before) / double(sample_faces) : 1.0;
  // The global error budget: the smallest error at which the chunks together keep no more
  // than the aim (binary search over every recorded error).
  std::vector<double> errs;
  for (uint32_t c : sample) errs.insert(errs.end(), curves[c].error.begin(), curves[c].error.end());
  std::sort(errs.begin(), errs.end());
  errs.erase(std::unique(errs.begin(), errs.end()), errs.end());
  auto total_at = [&](double e) {
    uint64_t t = 0;
    for (uint32_t c : sample) t += curves[c].faces_at(e, before[c]);
    return uint64_t(double(t) * scale_up);
  };
  // What this pass can reach at all (seams locked) bounds what it should aim for: the faces
  // the locks keep stay for the next pass, the rest is cut by the same ratio as the whole
  // (so that an early pass does not spend the error budget of the final one). A sampled
  // estimate aims 3% high: the next pass trims, nothing could undo an overshoot.
  const double F = double(pass.faces_before);
  const double min_reachable = double(total_at(errs.empty() ? 0.0 : errs.back()));
  double aim =
      F > 0 ? std::max(double(goal), double(goal) + min_reachable * (1.0 - double(goal) / F)) : 0.0;
  if (sampled) aim *= 1.03;
  double eps = errs.empty() ? 0.0 : errs.back();
  size_t lo = 0, hi = errs.size();
  while (lo < hi) {
    const size_t mid = (lo + hi) / 2;
    if (double(total_at(errs[mid])) <= aim)
      hi = mid;
    else
      lo = mid + 1;
  }
  if (lo < errs.size()) eps = errs[lo];
  // Each chunk stops where its curve reaches eps (the same error everywhere), never below its
  // floor; when the pass can reach the goal, what the discrete curves leave below it is
  // handed back to the chunks in proportion, so the goal is met closely. Sampled: each chunk
  // runs until its next collapse would exceed eps.
  std::vector<uint64_t> keep(L, 0);
  if (!sampled) {
    uint64_t sum_keep = 0;
    for (uint32_t c = 0; c < L; ++c) {
      keep[c] = std::max<uint64_t>(curves[c].faces_at(eps, before[c]),
                                   uint64_t(double(before[c]) * frac / 8));
      sum_keep += keep[c];
    }
    if (min_reachable <= double(goal) && sum_keep < goal && sum_keep > 0) {
      const double scale = double(goal) / double(sum_keep);
      for (uint32_t c = 0; c < L; ++c)
        keep[c] = std::min<uint64_t>(before[c], uint64_t(std::llround(keep[c] * scale)));
    }
  }
  const double limit =
      sampled ? (opt.max_error > 0 ? std::min(opt.max_error, eps) : eps) : opt.max_error;
  std::atomic<uint64_t> collapses{0};
  std::mutex mu;
  std::vector<SeamRecords> records(L);  // (for the rematch, while each chunk is in hand)
  mesh.for_each_chunk_mut(
      [&](Chunk& ch) {
        const uint64_t target =
            sampled ? uint64_t(double(ch.mesh.n_faces()) * frac / 8) : keep[ch.id];
        std::vector<qem::Step> st = std::move(steps[ch.id]);
        qem::Output o = simplify_chunk(ch, movable, opt, {target, 0}, limit, false, true,
                                       st.empty() ? nullptr : &st, &removed);
        records[ch.id] = seam_records_of(ch);
        collapses += o.collapses;
        chunk_error[ch.id] = o.max_error;
        chunk_faces[ch.id] = ch.mesh.n_faces();
        std::lock_guard<std::mutex> l(mu);
        res.max_error = std::max(res.max_error, o.max_error);
      },
      p2, task_bytes);
  rematch(mesh, &records);
  res.collapses += collapses;
  pass.faces_after = mesh.n_faces();
  pass.error_limit = eps;
  pass.seconds = since(pt);
  return pass;
}

}  // namespace

SimplifyResult simplify(ChunkedMesh& mesh, const Selection* movable, const SimplifyOptions& opt) {
  const auto t0 = Clock::now();
  check_options(opt);
  if (opt.keep_levels && !mesh.is_store())
    throw InvalidArgument(
        "simplify: keep_levels keeps the passes' chunks in a store; this mesh is in memory "
        "(import it into a store first)");
  if (movable) {  // (the seam index only for this check: on a big store it is not small)
    auto ix = mesh.seam_index();
    if (movable->kind() != ElementKind::Vertex)
      throw InvalidArgument("simplify: the selection must be a VertexSelection");
    if (movable->bits().chunk_sizes() != ix->layout(ElementKind::Vertex))
      throw InvalidArgument(
          "simplify: the selection was made for another mesh or before it "
          "changed");
  }
  // (in memory, before any chunk changes; a store's positions were checked on import, and
  // each chunk is checked again as it is simplified)
  if (!mesh.cache()) mesh.for_each_chunk([&](const Chunk& ch) { check_finite(ch); });
  SimplifyResult res;
  res.faces_before = mesh.n_faces();
  res.vertices_before = mesh.n_vertices();
  const Target want = target_of(opt, res.faces_before, res.vertices_before);
  res.target_faces = want.faces;
  res.target_vertices = want.vertices;
  if (opt.keep_unreferenced && want.vertices &&
      want.vertices < res.vertices_before) {  // (one read of the chunks)
    std::atomic<uint64_t> unreferenced{0};
    mesh.for_each_chunk([&](const Chunk& ch) { unreferenced += unreferenced_vertices(ch.mesh); });
    check_room(want, unreferenced, res.vertices_before);
  }
  // the faces aimed at: for a vertex target, from the counts as they are (each pass aims
  // again; the last, on one chunk, aims at the vertices themselves)
  auto goal_now = [&] { return faces_for(want, mesh.n_faces(), mesh.n_vertices()); };
  if (opt.progress && !opt.progress(0.0)) throw Cancelled();
  // The levels of detail: the input first (as it is, before the run marks any chunk), then
  // each pass's result, each chunk pointing to the chunk that holds it next (the same chunk
  // after a pass in place, its group after a regroup).
  // (levels kept by an earlier run lead to chunks this run replaces: they go either way)
  if (mesh.is_store()) mesh.clear_lod();
  if (opt.keep_levels) mesh.keep_lod_level(0.0, {});
  // Passes: all chunks with seams locked; then sibling chunks merged, and again, until the
  // goal is met within 1% or one chunk is left (or a pass gains nothing).
  const Selection* sel = nullptr;
  if (movable) {
    mesh.for_each_chunk_mut([&](Chunk& ch) {
      const std::vector<uint8_t> mk = movable->bits().to_mask(ch.id);
      auto p = ch.mesh.vertex_property<int>(kLockProperty, 0);
      for (Vertex v : ch.mesh.vertices()) p[v] = mk[v.idx()] ? 0 : 1;
    });
  }
  std::vector<uint32_t> lod_parent;  // of the last level kept, per chunk: its chunk now
  std::vector<double> pass_error;    // per chunk: the largest error of the last pass's collapses
  std::vector<uint64_t> pass_faces;  // per chunk: its faces after the last pass
  // A regrouping merges more than pairs only up to the faces of the largest chunk at the
  // start (see plan_groups), so that the chunks, and the passes' working sets, stay about the
  // size they started at.
  uint64_t group_cap = 0;
  if (const Manifest* man = mesh.manifest())
    for (const ChunkInfo& c : man->chunks) group_cap = std::max(group_cap, c.faces);
  auto keep_level = [&] {
    if (opt.keep_levels) mesh.keep_lod_level(res.max_error, std::move(lod_parent), pass_error);
  };
  auto regrouped_parents = [&](const std::vector<uint32_t>& first) {
    lod_parent.clear();
    for (uint32_t g = 0; g + 1 < first.size(); ++g)
      for (uint32_t c = first[g]; c < first[g + 1]; ++c) lod_parent.push_back(g);
  };
  // What fits the budget as one chunk (the chunk's mesh and the engine's working set): the
  // cache's largest share, which it gives up while the chunks are regrouped into one.
  const uint64_t budget = mesh.is_store() ? mesh.memory_budget().total() : 0;
  auto fits = [&](uint64_t faces) {
    return budget == 0 ||
           double(faces * kWorkBytesPerFace) <= double(budget) * MemoryBudget::kCacheCeiling;
  };
  bool aim_double = true;
  // (a run that fails or is cancelled keeps no levels: the last would not be the chunks)
  struct DropLevelsUnlessDone {
    ChunkedMesh& mesh;
    bool armed;
    ~DropLevelsUnlessDone() {
      if (armed) mesh.clear_lod();
    }
  } levels_guard{mesh, opt.keep_levels};
  for (int pass = 0; pass < 64; ++pass) {
    ProgressFn p;
    if (opt.progress) {
      const double base = 1.0 - std::pow(0.5, pass), span = std::pow(0.5, pass + 1);
      p = [&, base, span](double f) { return opt.progress(base + span * f); };
    }
    // When the whole mesh fits the budget as one chunk, it becomes one, simplified to the
    // goal before it is written (no seams left: the in-memory result).
    if (mesh.n_chunks() > 1 && fits(mesh.n_faces())) {
      const auto pt = Clock::now();
      SimplifyPass ps;
      ps.chunks = 1;
      ps.faces_before = mesh.n_faces();
      const uint32_t n = static_cast<uint32_t>(mesh.n_chunks());
      std::vector<PartitionNode> tree(1);
      tree[0].chunk = 0;
      regrouped_parents({0, n});
      mesh.regroup(
          {0, n},
          [&](const std::vector<const Chunk*>& ms, uint32_t g) {
            SimplifyResult one;
            Chunk c = simplify_merged(ms, g, opt, want, one);
            res.collapses += one.collapses;
            res.max_error = std::max(res.max_error, one.max_error);
            pass_error.assign(1, one.max_error);
            return c;
          },
          tree, p);
      rematch(mesh);
      ps.faces_after = mesh.n_faces();
      ps.error_limit = opt.max_error;
      ps.seconds = since(pt);
      res.passes.push_back(ps);
      keep_level();
      break;
    }
    // Else sibling chunks are merged after the first pass.
    if (pass > 0) {
      std::vector<PartitionNode> tree;
      const Manifest* man = mesh.manifest();
      std::vector<uint32_t> first =
          plan_groups(man ? man->partition : std::vector<PartitionNode>{},
                      static_cast<uint32_t>(mesh.n_chunks()), &tree, pass_faces, group_cap);
      regrouped_parents(first);
      std::vector<SeamRecords> records(first.size() - 1);
      mesh.regroup(
          first,
          [&](const std::vector<const Chunk*>& ms, uint32_t g) {
            Chunk c = merge_group(ms, g, first[g], first[g + 1]);
            records[g] = seam_records_of(c);
            return c;
          },
          tree);
      rematch(mesh, &records);
    }
    // If twice the goal fits as one chunk, the chunks stop there: the last half of the
    // collapses, which decide the largest error, are made with no seams in the way.
    // (with room to spare: what the seam locks keep must fit too)
    const uint64_t goal = goal_now();
    uint64_t pass_goal = goal;
    if (aim_double && mesh.n_chunks() > 1 && fits(3 * goal) && mesh.n_faces() > 2 * goal)
      pass_goal = 2 * goal;
    if (pass == 0) {  // (simplified in place: each chunk holds itself)
      lod_parent.resize(mesh.n_chunks());
      std::iota(lod_parent.begin(), lod_parent.end(), 0u);
    }
    SimplifyPass ps = chunk_pass(mesh, sel, opt, {pass_goal, pass_goal == goal ? want.vertices : 0},
                                 pass_goal == goal, res, p, pass_error, pass_faces);
    res.passes.push_back(ps);
    keep_level();
    release_free_memory();  // the pass's freed working memory: the budget is for the next
    const bool met = want.vertices ? double(mesh.n_vertices()) <= 1.01 * double(want.vertices)
                                   : double(mesh.n_faces()) <= 1.01 * double(goal);
    if (met || mesh.n_chunks() <= 1) break;
    if (pass > 0 && ps.faces_after >= ps.faces_before) {
      if (pass_goal == goal) break;  // nothing more to gain
      aim_double = false;            // the chunks stall above twice the goal: aim at the goal
    }
  }
  levels_guard.armed = false;
  if (movable)
    mesh.for_each_chunk_mut([&](Chunk& ch) { ch.mesh.remove_vertex_property(kLockProperty); });
  res.faces_after = mesh.n_faces();
  res.vertices_after = mesh.n_vertices();
  res.seconds = since(t0);
  if (opt.progress) opt.progress(1.0);
  return res;
}

}  // namespace meshpipe
