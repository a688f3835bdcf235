// Halfedge mesh. Connectivity layout and the incremental add_face with patch re-linking follow
// M. Botsch, S. Steinberg, S. Bischoff, L. Kobbelt, "OpenMesh - a generic and efficient
// polygon mesh data structure", OpenSG Symposium 2002, and D. Sieger, M. Botsch, "The Polygon
// Mesh Processing Library" (PMP), 2019.
#include "core/halfedge_mesh.h"

#include <algorithm>
#include <atomic>
#include <sstream>

namespace meshpipe {

namespace {
constexpr uint32_t kInvalid = Handle::kInvalidIndex;
const std::string kInternalPrefix = "mp:";
}  // namespace

HalfedgeMesh::HalfedgeMesh(uint32_t chunk_id) : chunk_id_(chunk_id) {
  points_ = VertexProperty<Vec3>(vprops_.add<Vec3>("mp:point", Vec3::Zero()));
  vconn_ = Property<Vertex, VConn>(vprops_.add<VConn>("mp:vconn"));
  hconn_ = Property<Halfedge, HConn>(hprops_.add<HConn>("mp:hconn"));
  fconn_ = Property<Face, FConn>(fprops_.add<FConn>("mp:fconn"));
  vdeleted_ = Property<Vertex, uint8_t>(vprops_.add<uint8_t>("mp:vdeleted", 0));
  edeleted_ = Property<Edge, uint8_t>(eprops_.add<uint8_t>("mp:edeleted", 0));
  fdeleted_ = Property<Face, uint8_t>(fprops_.add<uint8_t>("mp:fdeleted", 0));
}

void HalfedgeMesh::bind_internal() {
  points_ = VertexProperty<Vec3>(vprops_.get<Vec3>("mp:point"));
  vconn_ = Property<Vertex, VConn>(vprops_.get<VConn>("mp:vconn"));
  hconn_ = Property<Halfedge, HConn>(hprops_.get<HConn>("mp:hconn"));
  fconn_ = Property<Face, FConn>(fprops_.get<FConn>("mp:fconn"));
  vdeleted_ = Property<Vertex, uint8_t>(vprops_.get<uint8_t>("mp:vdeleted"));
  edeleted_ = Property<Edge, uint8_t>(eprops_.get<uint8_t>("mp:edeleted"));
  fdeleted_ = Property<Face, uint8_t>(fprops_.get<uint8_t>("mp:fdeleted"));
}

uint64_t HalfedgeMesh::new_uid() {
  static std::atomic<uint64_t> next{1};
  return next.fetch_add(1, std::memory_order_relaxed);
}

HalfedgeMesh::HalfedgeMesh(const HalfedgeMesh& o) {
  *this = o;
}

HalfedgeMesh& HalfedgeMesh::operator=(const HalfedgeMesh& o) {
  if (this == &o) return *this;
  uid_ = new_uid();
  ++edits_;
  ++renumberings_;
  chunk_id_ = o.chunk_id_;
  vprops_ = o.vprops_;
  hprops_ = o.hprops_;
  eprops_ = o.eprops_;
  fprops_ = o.fprops_;
  deleted_vertices_ = o.deleted_vertices_;
  deleted_edges_ = o.deleted_edges_;
  deleted_faces_ = o.deleted_faces_;
  has_garbage_ = o.has_garbage_;
  precision_ = o.precision_;
  metadata_ = o.metadata_;
  bind_internal();
  return *this;
}

HalfedgeMesh::HalfedgeMesh(HalfedgeMesh&&) noexcept = default;
HalfedgeMesh& HalfedgeMesh::operator=(HalfedgeMesh&&) noexcept = default;
HalfedgeMesh::~HalfedgeMesh() = default;

const std::string& HalfedgeMesh::check_name(const std::string& name) {
  if (name.empty()) throw InvalidArgument("property name must not be empty");
  if (name.compare(0, kInternalPrefix.size(), kInternalPrefix) == 0)
    throw InvalidArgument("property name '" + name + "' is reserved (prefix 'mp:')");
  return name;
}

std::vector<std::string> HalfedgeMesh::user_names(const PropertyContainer& c) {
  std::vector<std::string> out;
  for (auto& n : c.names())
    if (n.compare(0, kInternalPrefix.size(), kInternalPrefix) != 0) out.push_back(n);
  return out;
}

void HalfedgeMesh::reserve(size_t nv, size_t ne, size_t nf) {
  vprops_.reserve(nv);
  hprops_.reserve(2 * ne);
  eprops_.reserve(ne);
  fprops_.reserve(nf);
}

void HalfedgeMesh::clear() {
  uint32_t id = chunk_id_;
  *this = HalfedgeMesh(id);  // a new uid
}

// ------------------------------------------------------------------ construction

Vertex HalfedgeMesh::add_vertex(const Vec3& p) {
  if (vprops_.size() >= kInvalid - 1) throw BudgetError("too many vertices for one chunk");
  vprops_.push_back();
  ++edits_;
  Vertex v = vh(static_cast<uint32_t>(vprops_.size() - 1));
  points_[v] = p;
  return v;
}

Halfedge HalfedgeMesh::new_edge(Vertex start, Vertex end) {
  if (hprops_.size() >= kInvalid - 2) throw BudgetError("too many edges for one chunk");
  eprops_.push_back();
  hprops_.push_back();
  hprops_.push_back();
  ++edits_;
  Halfedge h0 = hh(static_cast<uint32_t>(hprops_.size() - 2));
  Halfedge h1 = hh(static_cast<uint32_t>(hprops_.size() - 1));
  set_vertex(h0, end);
  set_vertex(h1, start);
  return h0;
}

Face HalfedgeMesh::new_face() {
  if (fprops_.size() >= kInvalid - 1) throw BudgetError("too many faces for one chunk");
  fprops_.push_back();
  ++edits_;
  return fh(static_cast<uint32_t>(fprops_.size() - 1));
}

Face HalfedgeMesh::add_triangle(Vertex v0, Vertex v1, Vertex v2) {
  return add_face({v0, v1, v2});
}

Face HalfedgeMesh::add_quad(Vertex v0, Vertex v1, Vertex v2, Vertex v3) {
  return add_face({v0, v1, v2, v3});
}

Halfedge HalfedgeMesh::find_halfedge(Vertex start, Vertex end) const {
  Halfedge h = halfedge(start);
  const Halfedge hh0 = h;
  if (h.is_valid()) {
    do {
      if (to_vertex(h) == end) return h;
      h = cw_rotated_halfedge(h);
    } while (h != hh0);
  }
  return Halfedge();
}

Edge HalfedgeMesh::find_edge(Vertex a, Vertex b) const {
  Halfedge h = find_halfedge(a, b);
  return h.is_valid() ? edge(h) : Edge();
}

void HalfedgeMesh::adjust_outgoing_halfedge(Vertex v) {
  Halfedge h = halfedge(v);
  const Halfedge hh0 = h;
  if (h.is_valid()) {
    do {
      if (is_boundary(h)) {
        set_halfedge(v, h);
        return;
      }
      h = cw_rotated_halfedge(h);
    } while (h != hh0);
  }
}

Face HalfedgeMesh::add_face(const std::vector<Vertex>& vertices) {
  const size_t n = vertices.size();
  if (n < 3) throw InvalidArgument("add_face: a face needs at least 3 vertices");
  for (size_t i = 0; i < n; ++i) {
    if (!is_valid(vertices[i]) || is_deleted(vertices[i]))
      throw InvalidArgument("add_face: invalid vertex handle");
    for (size_t j = i + 1; j < n; ++j)
      if (vertices[i] == vertices[j])
        throw TopologyError("add_face: repeated vertex " + std::to_string(vertices[i].idx()));
  }

  auto& halfedges = af_halfedges_;
  auto& is_new = af_is_new_;
  auto& needs_adjust = af_needs_adjust_;
  auto& next_cache = af_next_cache_;
  halfedges.assign(n, Halfedge());
  is_new.assign(n, 0);
  needs_adjust.assign(n, 0);
  next_cache.clear();

  // Test for topological errors before changing anything.
  for (size_t i = 0, ii = 1; i < n; ++i, ++ii, ii %= n) {
    if (!is_boundary(vertices[i]))
      throw TopologyError("add_face: complex vertex " + std::to_string(vertices[i].idx()));
    halfedges[i] = find_halfedge(vertices[i], vertices[ii]);
    is_new[i] = !halfedges[i].is_valid();
    if (!is_new[i] && !is_boundary(halfedges[i]))
      throw TopologyError("add_face: complex edge " + std::to_string(vertices[i].idx()) + "-" +
                          std::to_string(vertices[ii].idx()));
  }

  // Re-link patches where two existing edges meet at a vertex but are not consecutive.
  for (size_t i = 0, ii = 1; i < n; ++i, ++ii, ii %= n) {
    if (!is_new[i] && !is_new[ii]) {
      Halfedge inner_prev = halfedges[i];
      Halfedge inner_next = halfedges[ii];
      if (next_halfedge(inner_prev) != inner_next) {
        // Search a free gap between boundary_prev and boundary_next.
        Halfedge outer_prev = opposite_halfedge(inner_next);
        Halfedge boundary_prev = outer_prev;
        do {
          boundary_prev = opposite_halfedge(next_halfedge(boundary_prev));
        } while (!is_boundary(boundary_prev) || boundary_prev == inner_prev);
        Halfedge boundary_next = next_halfedge(boundary_prev);
        if (boundary_next == inner_next)
          throw TopologyError("add_face: patch re-linking failed at vertex " +
                              std::to_string(vertices[ii].idx()));
        Halfedge patch_start = next_halfedge(inner_prev);
        Halfedge patch_end = prev_halfedge(inner_next);
        next_cache.emplace_back(boundary_prev, patch_start);
        next_cache.emplace_back(patch_end, boundary_next);
        next_cache.emplace_back(inner_prev, inner_next);
      }
    }
  }

  for (size_t i = 0, ii = 1; i < n; ++i, ++ii, ii %= n)
    if (is_new[i]) halfedges[i] = new_edge(vertices[i], vertices[ii]);

  Face f = new_face();
  set_halfedge(f, halfedges[n - 1]);

  for (size_t i = 0, ii = 1; i < n; ++i, ++ii, ii %= n) {
    Vertex v = vertices[ii];
    Halfedge inner_prev = halfedges[i];
    Halfedge inner_next = halfedges[ii];
    int id = (is_new[i] ? 1 : 0) | (is_new[ii] ? 2 : 0);
    if (id) {
      Halfedge outer_prev = opposite_halfedge(inner_next);
      Halfedge outer_next = opposite_halfedge(inner_prev);
      switch (id) {
        case 1: {  // prev is new, next is old
          Halfedge boundary_prev = prev_halfedge(inner_next);
          next_cache.emplace_back(boundary_prev, outer_next);
          set_halfedge(v, outer_next);
          break;
        }
        case 2: {  // next is new, prev is old
          Halfedge boundary_next = next_halfedge(inner_prev);
          next_cache.emplace_back(outer_prev, boundary_next);
          set_halfedge(v, boundary_next);
          break;
        }
        case 3: {  // both are new
          if (!halfedge(v).is_valid()) {
            set_halfedge(v, outer_next);
            next_cache.emplace_back(outer_prev, outer_next);
          } else {
            Halfedge boundary_next = halfedge(v);
            Halfedge boundary_prev = prev_halfedge(boundary_next);
            next_cache.emplace_back(boundary_prev, outer_next);
            next_cache.emplace_back(outer_prev, boundary_next);
          }
          break;
        }
      }
      next_cache.emplace_back(inner_prev, inner_next);
    } else {
      needs_adjust[ii] = (halfedge(v) == inner_next);
    }
    set_face(halfedges[i], f);
  }

  for (auto& [a, b] : next_cache) set_next_halfedge(a, b);
  for (size_t i = 0; i < n; ++i)
    if (needs_adjust[i]) adjust_outgoing_halfedge(vertices[i]);
  return f;
}

// ------------------------------------------------------------------ queries

bool HalfedgeMesh::is_boundary(Face f) const {
  Halfedge h = halfedge(f);
  const Halfedge hh0 = h;
  do {
    if (is_boundary(opposite_halfedge(h))) return true;
    h = next_halfedge(h);
  } while (h != hh0);
  return false;
}

bool HalfedgeMesh::is_manifold(Vertex v) const {
  // The halfedge structure holds one fan per vertex: count boundary gaps.
  int gaps = 0;
  for (Halfedge h : halfedges(v))
    if (is_boundary(h)) ++gaps;
  return gaps < 2;
}

size_t HalfedgeMesh::valence(Vertex v) const {
  size_t n = 0;
  for (Halfedge h : halfedges(v)) {
    (void)h;
    ++n;
  }
  return n;
}

size_t HalfedgeMesh::valence(Face f) const {
  size_t n = 0;
  for (Halfedge h : halfedges(f)) {
    (void)h;
    ++n;
  }
  return n;
}

bool HalfedgeMesh::is_triangle_mesh() const {
  for (Face f : faces())
    if (valence(f) != 3) return false;
  return true;
}

std::vector<Face> HalfedgeMesh::faces(Vertex v) const {
  std::vector<Face> out;
  for (Halfedge h : halfedges(v)) {
    Face f = face(h);
    if (f.is_valid()) out.push_back(f);
  }
  return out;
}

BBox HalfedgeMesh::bounds() const {
  BBox b;
  for (Vertex v : vertices()) b.add(position(v));
  return b;
}

// ------------------------------------------------------------------ deletion

void HalfedgeMesh::delete_vertex(Vertex v) {
  if (is_deleted(v)) return;
  std::vector<Face> incident = faces(v);
  for (Face f : incident) delete_face(f);
  if (!is_deleted(v)) {
    ++edits_;
    vdeleted_[v] = 1;
    ++deleted_vertices_;
    has_garbage_ = true;
  }
}

void HalfedgeMesh::delete_edge(Edge e) {
  if (is_deleted(e)) return;
  Face f0 = face(halfedge(e, 0));
  Face f1 = face(halfedge(e, 1));
  if (f0.is_valid()) delete_face(f0);
  if (f1.is_valid()) delete_face(f1);
}

void HalfedgeMesh::delete_face(Face f) {
  if (is_deleted(f)) return;
  ++edits_;
  fdeleted_[f] = 1;
  ++deleted_faces_;
  has_garbage_ = true;

  std::vector<Edge> dead_edges;
  std::vector<Vertex> verts;
  dead_edges.reserve(4);
  verts.reserve(4);
  {
    Halfedge h = halfedge(f);
    const Halfedge h0 = h;
    do {
      set_face(h, Face());
      if (is_boundary(opposite_halfedge(h))) dead_edges.push_back(edge(h));
      verts.push_back(to_vertex(h));
      h = next_halfedge(h);
    } while (h != h0);
  }

  for (Edge e : dead_edges) {
    Halfedge h0 = halfedge(e, 0);
    Vertex v0 = to_vertex(h0);
    Halfedge next0 = next_halfedge(h0);
    Halfedge prev0 = prev_halfedge(h0);
    Halfedge h1 = halfedge(e, 1);
    Vertex v1 = to_vertex(h1);
    Halfedge next1 = next_halfedge(h1);
    Halfedge prev1 = prev_halfedge(h1);

    set_next_halfedge(prev0, next1);
    set_next_halfedge(prev1, next0);

    if (!edeleted_[e]) {
      edeleted_[e] = 1;
      ++deleted_edges_;
    }
    if (halfedge(v0) == h1) {
      if (next0 == h1) {
        if (!vdeleted_[v0]) {
          vdeleted_[v0] = 1;
          ++deleted_vertices_;
        }
      } else {
        set_halfedge(v0, next0);
      }
    }
    if (halfedge(v1) == h0) {
      if (next1 == h0) {
        if (!vdeleted_[v1]) {
          vdeleted_[v1] = 1;
          ++deleted_vertices_;
        }
      } else {
        set_halfedge(v1, next1);
      }
    }
  }
  for (Vertex v : verts)
    if (!is_deleted(v)) adjust_outgoing_halfedge(v);
}

void HalfedgeMesh::garbage_collection() {
  if (!has_garbage_) return;
  ++edits_;
  ++renumberings_;
  const size_t nv = vertices_size(), ne = edges_size(), nf = faces_size();

  // Old index -> new index (kInvalid for deleted), keeping relative order.
  std::vector<uint32_t> vmap(nv, kInvalid), emap(ne, kInvalid), fmap(nf, kInvalid);
  uint32_t cv = 0, ce = 0, cf = 0;
  for (size_t i = 0; i < nv; ++i)
    if (!vdeleted_.vector()[i]) vmap[i] = cv++;
  for (size_t i = 0; i < ne; ++i)
    if (!edeleted_.vector()[i]) emap[i] = ce++;
  for (size_t i = 0; i < nf; ++i)
    if (!fdeleted_.vector()[i]) fmap[i] = cf++;
  auto hmap = [&](uint32_t h) -> uint32_t {
    if (h == kInvalid) return kInvalid;
    uint32_t e = emap[h >> 1];
    return e == kInvalid ? kInvalid : (e << 1) | (h & 1u);
  };

  // Remap connectivity in place (before moving elements).
  for (size_t i = 0; i < nv; ++i)
    if (vmap[i] != kInvalid) vconn_.vector()[i].halfedge = hmap(vconn_.vector()[i].halfedge);
  for (size_t i = 0; i < 2 * ne; ++i) {
    if (emap[i >> 1] == kInvalid) continue;
    HConn& c = hconn_.vector()[i];
    c.vertex = c.vertex == kInvalid ? kInvalid : vmap[c.vertex];
    c.next = hmap(c.next);
    c.prev = hmap(c.prev);
    c.face = c.face == kInvalid ? kInvalid : fmap[c.face];
  }
  for (size_t i = 0; i < nf; ++i)
    if (fmap[i] != kInvalid) fconn_.vector()[i].halfedge = hmap(fconn_.vector()[i].halfedge);

  // Compact every property array (new index <= old index, so a forward pass is safe).
  auto compact = [](PropertyContainer& c, const std::vector<uint32_t>& map, size_t per,
                    size_t n_new) {
    for (auto& a : c.arrays()) {
      for (size_t i = 0; i < map.size(); ++i) {
        if (map[i] == kInvalid || map[i] == i) continue;
        for (size_t k = 0; k < per; ++k) a->copy_from(*a, i * per + k, map[i] * per + k);
      }
    }
    c.resize(n_new * per);
  };
  compact(vprops_, vmap, 1, cv);
  compact(eprops_, emap, 1, ce);
  compact(hprops_, emap, 2, ce);
  compact(fprops_, fmap, 1, cf);

  deleted_vertices_ = deleted_edges_ = deleted_faces_ = 0;
  has_garbage_ = false;
}

// ------------------------------------------------------------------ validation

TopologyCheck HalfedgeMesh::check_topology() const {
  TopologyCheck out;
  auto fail = [&](const std::string& s) {
    if (out.errors.size() < 100) out.errors.push_back(s);
  };
  auto name = [](const char* kind, uint32_t i) {
    return std::string(kind) + " " + std::to_string(i);
  };
  const uint32_t nh = static_cast<uint32_t>(halfedges_size());
  const uint32_t nv = static_cast<uint32_t>(vertices_size());
  const uint32_t nf = static_cast<uint32_t>(faces_size());

  if (vprops_.size() != vconn_.vector().size() || hprops_.size() != 2 * eprops_.size())
    fail("property arrays out of step with element counts");

  size_t live_v = 0, live_e = 0, live_f = 0;
  for (uint32_t i = 0; i < nv; ++i) live_v += !vdeleted_.vector()[i];
  for (uint32_t i = 0; i < edges_size(); ++i) live_e += !edeleted_.vector()[i];
  for (uint32_t i = 0; i < nf; ++i) live_f += !fdeleted_.vector()[i];
  if (live_v != n_vertices()) fail("deleted-vertex count is wrong");
  if (live_e != n_edges()) fail("deleted-edge count is wrong");
  if (live_f != n_faces()) fail("deleted-face count is wrong");

  std::vector<uint32_t> outgoing(nv, 0);
  for (uint32_t i = 0; i < nh && out.errors.size() < 100; ++i) {
    Halfedge h = hh(i);
    if (is_deleted(h)) continue;
    const HConn& c = hconn_.vector()[i];
    if (c.vertex >= nv || vdeleted_.vector()[c.vertex]) {
      fail(name("halfedge", i) + ": bad or deleted to-vertex");
      continue;
    }
    if (c.next >= nh || c.prev >= nh) {
      fail(name("halfedge", i) + ": bad next/prev");
      continue;
    }
    if (is_deleted(hh(c.next)) || is_deleted(hh(c.prev)))
      fail(name("halfedge", i) + ": next/prev is deleted");
    if (hconn_.vector()[c.next].prev != i) fail(name("halfedge", i) + ": prev(next(h)) != h");
    if (hconn_.vector()[c.prev].next != i) fail(name("halfedge", i) + ": next(prev(h)) != h");
    if (from_vertex(hh(c.next)) != vh(c.vertex))
      fail(name("halfedge", i) + ": next does not start where h ends");
    if (c.vertex == hconn_.vector()[i ^ 1u].vertex)
      fail(name("halfedge", i) + ": edge with both ends at one vertex");
    if (c.face != kInvalid) {
      if (c.face >= nf || fdeleted_.vector()[c.face])
        fail(name("halfedge", i) + ": bad or deleted face");
      else if (hconn_.vector()[c.next].face != c.face)
        fail(name("halfedge", i) + ": next halfedge has another face");
    } else if (hconn_.vector()[i ^ 1u].face == kInvalid) {
      fail(name("edge", i >> 1) + ": both halfedges are boundary (edge without face)");
    }
    ++outgoing[hconn_.vector()[i ^ 1u].vertex];
  }

  for (uint32_t i = 0; i < nf && out.errors.size() < 100; ++i) {
    if (fdeleted_.vector()[i]) continue;
    uint32_t h = fconn_.vector()[i].halfedge;
    if (h >= nh || is_deleted(hh(h)) || hconn_.vector()[h].face != i) {
      fail(name("face", i) + ": halfedge does not belong to it");
      continue;
    }
    size_t n = 0;
    Halfedge x = hh(h);
    do {
      if (++n > nh) break;
      x = next_halfedge(x);
    } while (x != hh(h));
    if (n > nh)
      fail(name("face", i) + ": halfedge loop does not close");
    else if (n < 3)
      fail(name("face", i) + ": fewer than 3 sides");
  }

  for (uint32_t i = 0; i < nv && out.errors.size() < 100; ++i) {
    if (vdeleted_.vector()[i]) continue;
    uint32_t h = vconn_.vector()[i].halfedge;
    if (h == kInvalid) {
      if (outgoing[i] != 0) fail(name("vertex", i) + ": isolated but has halfedges");
      continue;
    }
    if (h >= nh || is_deleted(hh(h)) || from_vertex(hh(h)) != vh(i)) {
      fail(name("vertex", i) + ": halfedge does not start at it");
      continue;
    }
    // Circulating from halfedge(v) must reach every outgoing halfedge, and a vertex with a
    // boundary gap must point at a boundary halfedge.
    size_t n = 0, gaps = 0;
    Halfedge x = hh(h);
    do {
      if (++n > outgoing[i]) break;
      if (is_boundary(x)) ++gaps;
      x = cw_rotated_halfedge(x);
    } while (x != hh(h));
    if (n != outgoing[i])
      fail(name("vertex", i) + ": one-ring does not reach all " + std::to_string(outgoing[i]) +
           " outgoing halfedges (non-manifold)");
    // Several gaps (a vertex joining separate fans, as deletion can leave) are a valid
    // structure; is_manifold() reports them.
    if (gaps >= 1 && !is_boundary(hh(h)))
      fail(name("vertex", i) + ": boundary vertex whose halfedge is not a boundary halfedge");
  }
  return out;
}

const char* property_type_name(PropertyType t) {
  switch (t) {
    case PropertyType::Int:
      return "int";
    case PropertyType::Float:
      return "float";
    case PropertyType::Double:
      return "double";
    case PropertyType::Vec2:
      return "vec2";
    case PropertyType::Vec3:
      return "vec3";
    case PropertyType::Vec4:
      return "vec4";
    case PropertyType::Other:
      return "other";
  }
  return "other";
}

}  // namespace meshpipe
