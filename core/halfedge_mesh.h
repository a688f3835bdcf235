// The per-chunk halfedge mesh of MeshPipe (PMP/OpenMesh style) for polygon meshes.
//
// Storage: vertex -> one outgoing halfedge; halfedge -> to-vertex, next, prev, face;
// face -> one halfedge; the two halfedges of edge e are 2e and 2e+1 (opposite = h ^ 1).
// Deletion only marks elements; garbage_collection() compacts them and keeps every property
// in step. Boundary halfedges have no face; a boundary vertex's halfedge is a boundary one.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/handles.h"
#include "core/mesh_stream.h"
#include "core/properties.h"
#include "core/types.h"

namespace meshpipe {

template <class H>
using ElementProperty = Property<H, int32_t>;
template <class T>
using VertexProperty = Property<Vertex, T>;
template <class T>
using HalfedgeProperty = Property<Halfedge, T>;
template <class T>
using EdgeProperty = Property<Edge, T>;
template <class T>
using FaceProperty = Property<Face, T>;

/// What building a mesh from an indexed polygon soup found and did. The counts before the
/// split describe the input as given (the `info` report uses them).
struct BuildReport {
  uint64_t input_vertices = 0;             ///< vertices given
  uint64_t referenced_vertices = 0;        ///< of those, used by at least one face
  uint64_t input_faces = 0;                ///< faces given
  uint64_t faces_by_arity[3] = {0, 0, 0};  ///< triangles, quads, n-gons (n > 4) as given
  std::vector<std::pair<uint32_t, uint64_t>> arity_counts;  ///< (arity, count), ascending
  uint64_t edges = 0;                 ///< distinct undirected edges of the faces
  uint64_t boundary_edges = 0;        ///< edges used by exactly one face
  uint64_t boundary_loops = 0;        ///< connected groups of boundary edges
  uint64_t components = 0;            ///< groups of faces connected through shared vertices
  uint64_t nonmanifold_edges = 0;     ///< edges used by more than two faces
  uint64_t inconsistent_edges = 0;    ///< edges used twice in the same direction
  uint64_t nonmanifold_vertices = 0;  ///< vertices whose faces form several edge-connected fans
  uint64_t degenerate_faces = 0;      ///< faces with a repeated vertex index (dropped)
  uint64_t split_vertices = 0;        ///< vertices that had to be split
  uint64_t vertices_added = 0;        ///< vertex copies created by the split
  uint64_t faces_added = 0;           ///< faces in the built mesh
};

/// The connectivity of a mesh as plain index arrays (Handle::kInvalidIndex means "none"), for
/// storage and bulk transfer. Halfedge 2e and 2e+1 are the two halves of edge e.
struct MeshConnectivity {
  std::vector<uint32_t> vertex_halfedge;  ///< per vertex: one outgoing halfedge, or none
  std::vector<uint32_t> halfedge_vertex;  ///< per halfedge: its to-vertex
  std::vector<uint32_t> halfedge_next;    ///< per halfedge: next halfedge of its loop
  /// per halfedge: previous halfedge; may be left empty on import (derived from next)
  std::vector<uint32_t> halfedge_prev;
  std::vector<uint32_t> halfedge_face;  ///< per halfedge: its face, or none (boundary)
  std::vector<uint32_t> face_halfedge;  ///< per face: one of its halfedges
};

/// Result of HalfedgeMesh::check_topology(): empty `errors` means the structure is valid.
struct TopologyCheck {
  std::vector<std::string> errors;  ///< at most 100, each naming the element
  bool ok() const { return errors.empty(); }
  explicit operator bool() const { return ok(); }
};

/// A polygon mesh with halfedge connectivity and named properties.
class HalfedgeMesh {
 public:
  /// Create an empty mesh; handles it gives out carry `chunk_id` in their high 32 bits.
  explicit HalfedgeMesh(uint32_t chunk_id = 0);
  HalfedgeMesh(const HalfedgeMesh& other);
  HalfedgeMesh& operator=(const HalfedgeMesh& other);
  HalfedgeMesh(HalfedgeMesh&&) noexcept;
  HalfedgeMesh& operator=(HalfedgeMesh&&) noexcept;
  ~HalfedgeMesh();

  uint32_t chunk_id() const { return chunk_id_; }

  // ---------------------------------------------------------------- identity and changes
  // For holders of indices into the mesh (selections, iterators, numpy views in Python) to
  // tell whether what they hold still means what it meant.
  /// Unique among the meshes of the process; a copy, clear() and assignment give a new one,
  /// a move keeps it.
  uint64_t uid() const { return uid_; }
  /// Changes whenever elements are added, deleted or garbage-collected.
  uint64_t edits() const { return edits_; }
  /// Changes whenever indices change meaning (garbage collection, clear, assignment).
  uint64_t renumberings() const { return renumberings_; }

  // ---------------------------------------------------------------- construction

  /// Add an isolated vertex at `p`.
  Vertex add_vertex(const Vec3& p);
  /// Add a triangle; throws TopologyError if it would make the mesh non-manifold.
  Face add_triangle(Vertex v0, Vertex v1, Vertex v2);
  /// Add a quad; throws TopologyError if it would make the mesh non-manifold.
  Face add_quad(Vertex v0, Vertex v1, Vertex v2, Vertex v3);
  /// Add a polygon of 3 or more distinct vertices in counter-clockwise order.
  /// @param vertices  valid, distinct vertices of this mesh
  /// @throws TopologyError on a complex vertex or edge, InvalidArgument on bad handles
  Face add_face(const std::vector<Vertex>& vertices);

  /// Build the faces of a mesh that so far has only vertices, from an indexed polygon soup,
  /// repairing what a halfedge mesh cannot hold: faces with a repeated index are dropped,
  /// non-manifold edges are cut (one consistently oriented pair of faces stays joined) and
  /// vertices whose faces form several fans are split into one copy per fan (properties
  /// copied). Face f of the result has halfedge(f) pointing to its first corner and the face's
  /// next-loop visits the corners in input order.
  /// @param offsets  n_faces+1 offsets into `indices`, offsets[0] == 0
  /// @param indices  vertex indices, each < n_vertices()
  /// @param n_faces  number of faces
  /// @param face_source  if not null, receives for each built face its input face index
  /// @param keep_fans    if not null, one flag per vertex: 1 = never split this vertex; its
  ///                     fans stay joined in one vertex (a chunk's seam vertex whose fans meet
  ///                     in a neighbouring chunk)
  /// @throws InvalidArgument if the mesh has faces already or an index is out of range
  BuildReport build_from_polygons(const uint64_t* offsets, const uint64_t* indices, size_t n_faces,
                                  std::vector<uint64_t>* face_source = nullptr,
                                  const std::vector<uint8_t>* keep_fans = nullptr);

  /// Reserve room for this many elements.
  void reserve(size_t n_vertices, size_t n_edges, size_t n_faces);
  /// Remove every element and every property.
  void clear();

  // ---------------------------------------------------------------- counts
  /// Counts of elements that are not deleted.
  size_t n_vertices() const { return vprops_.size() - deleted_vertices_; }
  size_t n_halfedges() const { return hprops_.size() - 2 * deleted_edges_; }
  size_t n_edges() const { return eprops_.size() - deleted_edges_; }
  size_t n_faces() const { return fprops_.size() - deleted_faces_; }
  /// Sizes of the storage arrays, deleted elements included (valid index range).
  size_t vertices_size() const { return vprops_.size(); }
  size_t halfedges_size() const { return hprops_.size(); }
  size_t edges_size() const { return eprops_.size(); }
  size_t faces_size() const { return fprops_.size(); }
  bool is_empty() const { return n_vertices() == 0; }
  bool has_garbage() const { return has_garbage_; }

  // ---------------------------------------------------------------- handles
  Vertex vertex_handle(uint32_t i) const { return Vertex(chunk_id_, i); }
  Halfedge halfedge_handle(uint32_t i) const { return Halfedge(chunk_id_, i); }
  Edge edge_handle(uint32_t i) const { return Edge(chunk_id_, i); }
  Face face_handle(uint32_t i) const { return Face(chunk_id_, i); }
  /// True if `h` indexes an element of this mesh (deleted ones included).
  bool is_valid(Vertex v) const { return v.is_valid() && v.idx() < vertices_size(); }
  bool is_valid(Halfedge h) const { return h.is_valid() && h.idx() < halfedges_size(); }
  bool is_valid(Edge e) const { return e.is_valid() && e.idx() < edges_size(); }
  bool is_valid(Face f) const { return f.is_valid() && f.idx() < faces_size(); }
  bool is_deleted(Vertex v) const { return vdeleted_[v.idx()] != 0; }
  bool is_deleted(Halfedge h) const { return edeleted_[h.idx() >> 1] != 0; }
  bool is_deleted(Edge e) const { return edeleted_[e.idx()] != 0; }
  bool is_deleted(Face f) const { return fdeleted_[f.idx()] != 0; }

  // ---------------------------------------------------------------- connectivity
  /// One outgoing halfedge of `v` (a boundary one if `v` is on the boundary); invalid if
  /// `v` is isolated.
  Halfedge halfedge(Vertex v) const { return hh(vconn_[v.idx()].halfedge); }
  /// One halfedge of `f`.
  Halfedge halfedge(Face f) const { return hh(fconn_[f.idx()].halfedge); }
  /// Halfedge `i` (0 or 1) of `e`.
  Halfedge halfedge(Edge e, unsigned i) const { return hh((e.idx() << 1) + i); }
  Vertex to_vertex(Halfedge h) const { return vh(hconn_[h.idx()].vertex); }
  Vertex from_vertex(Halfedge h) const { return to_vertex(opposite_halfedge(h)); }
  Halfedge next_halfedge(Halfedge h) const { return hh(hconn_[h.idx()].next); }
  Halfedge prev_halfedge(Halfedge h) const { return hh(hconn_[h.idx()].prev); }
  Halfedge opposite_halfedge(Halfedge h) const { return hh(h.idx() ^ 1u); }
  /// Next outgoing halfedge of from_vertex(h), clockwise.
  Halfedge cw_rotated_halfedge(Halfedge h) const { return next_halfedge(opposite_halfedge(h)); }
  /// Next outgoing halfedge of from_vertex(h), counter-clockwise.
  Halfedge ccw_rotated_halfedge(Halfedge h) const { return opposite_halfedge(prev_halfedge(h)); }
  Edge edge(Halfedge h) const { return Edge(chunk_id_, h.idx() >> 1); }
  /// The face of `h`; invalid for a boundary halfedge.
  Face face(Halfedge h) const { return fh(hconn_[h.idx()].face); }
  Vertex vertex(Edge e, unsigned i) const { return to_vertex(halfedge(e, i)); }
  Face face(Edge e, unsigned i) const { return face(halfedge(e, i)); }
  /// The halfedge from `start` to `end`, or an invalid one.
  Halfedge find_halfedge(Vertex start, Vertex end) const;
  Edge find_edge(Vertex a, Vertex b) const;

  /// Boundary tests: true mesh boundary only (never chunk seams, which the chunked mesh
  /// handles above this class). An isolated vertex counts as boundary.
  bool is_boundary(Vertex v) const {
    Halfedge h = halfedge(v);
    return !(h.is_valid() && face(h).is_valid());
  }
  bool is_boundary(Halfedge h) const { return !face(h).is_valid(); }
  bool is_boundary(Edge e) const {
    return is_boundary(halfedge(e, 0)) || is_boundary(halfedge(e, 1));
  }
  /// A face is on the boundary if one of its edges is.
  bool is_boundary(Face f) const;
  bool is_isolated(Vertex v) const { return !halfedge(v).is_valid(); }
  /// True if the vertex has one fan of faces (the structure guarantees it for valid meshes).
  bool is_manifold(Vertex v) const;
  size_t valence(Vertex v) const;
  size_t valence(Face f) const;
  bool is_triangle_mesh() const;

  // ---------------------------------------------------------------- geometry
  Vec3& position(Vertex v) { return points_[v]; }
  const Vec3& position(Vertex v) const { return points_[v]; }
  HugeVector<Vec3>& positions() { return points_.vector(); }
  const HugeVector<Vec3>& positions() const { return points_.vector(); }
  /// Precision of positions in the file they came from (for writing them back exactly).
  Precision precision() const { return precision_; }
  void set_precision(Precision p) { precision_ = p; }
  BBox bounds() const;
  /// Bytes the mesh holds in memory (all property arrays, connectivity included).
  size_t memory_bytes() const {
    return vprops_.bytes() + hprops_.bytes() + eprops_.bytes() + fprops_.bytes();
  }

  // ---------------------------------------------------------------- iteration
  template <class H>
  class Iterator {
   public:
    Iterator(const HalfedgeMesh* m, uint32_t i, uint32_t end) : m_(m), i_(i), end_(end) { skip(); }
    H operator*() const { return H(m_->chunk_id_, i_); }
    Iterator& operator++() {
      ++i_;
      skip();
      return *this;
    }
    bool operator!=(const Iterator& o) const { return i_ != o.i_; }
    bool operator==(const Iterator& o) const { return i_ == o.i_; }

   private:
    void skip() {
      if (!m_->has_garbage_) return;
      while (i_ < end_ && m_->is_deleted(H(m_->chunk_id_, i_))) ++i_;
    }
    const HalfedgeMesh* m_;
    uint32_t i_, end_;
  };
  template <class H>
  struct Range {
    Iterator<H> b, e;
    Iterator<H> begin() const { return b; }
    Iterator<H> end() const { return e; }
  };
  /// All elements that are not deleted, in index order.
  Range<Vertex> vertices() const { return range<Vertex>(vertices_size()); }
  Range<Halfedge> halfedges() const { return range<Halfedge>(halfedges_size()); }
  Range<Edge> edges() const { return range<Edge>(edges_size()); }
  Range<Face> faces() const { return range<Face>(faces_size()); }

  /// Circulator over the one-ring of a vertex or the loop of a face. `Get` maps the current
  /// halfedge to the value handed out.
  template <class T, int Mode>
  class Circulator {
   public:
    Circulator(const HalfedgeMesh* m, Halfedge start) : m_(m), h_(start), start_(start) {
      active_ = !start.is_valid();
    }
    T operator*() const;
    Circulator& operator++() {
      h_ = (Mode < 3) ? m_->cw_rotated_halfedge(h_) : m_->next_halfedge(h_);
      active_ = true;
      return *this;
    }
    bool operator!=(const Circulator& o) const { return !(*this == o); }
    bool operator==(const Circulator& o) const { return active_ && h_ == o.h_; }
    Circulator begin() const {
      Circulator c = *this;
      c.active_ = !start_.is_valid();
      c.h_ = start_;
      return c;
    }
    Circulator end() const {
      Circulator c = *this;
      c.active_ = true;
      c.h_ = start_;
      return c;
    }

   private:
    const HalfedgeMesh* m_;
    Halfedge h_, start_;
    bool active_;
  };
  // Modes: 0 vertex->vertices, 1 vertex->outgoing halfedges, 2 vertex->faces (skips
  // boundary), 3 face->vertices, 4 face->halfedges.
  using VertexAroundVertex = Circulator<Vertex, 0>;
  using HalfedgeAroundVertex = Circulator<Halfedge, 1>;
  using FaceAroundVertex = Circulator<Face, 2>;
  using VertexAroundFace = Circulator<Vertex, 3>;
  using HalfedgeAroundFace = Circulator<Halfedge, 4>;

  /// Neighbour vertices of `v`, clockwise.
  VertexAroundVertex vertices(Vertex v) const { return {this, halfedge(v)}; }
  /// Outgoing halfedges of `v`, clockwise.
  HalfedgeAroundVertex halfedges(Vertex v) const { return {this, halfedge(v)}; }
  /// Faces around `v` (boundary gaps skipped).
  std::vector<Face> faces(Vertex v) const;
  /// Vertices of `f` in order.
  VertexAroundFace vertices(Face f) const { return {this, halfedge(f)}; }
  /// Halfedges of `f` in order.
  HalfedgeAroundFace halfedges(Face f) const { return {this, halfedge(f)}; }

  // ---------------------------------------------------------------- deletion
  /// Delete `v` and every face around it.
  void delete_vertex(Vertex v);
  /// Delete the faces of `e` (and so `e`).
  void delete_edge(Edge e);
  /// Delete `f`; edges and vertices left without faces are deleted with it.
  void delete_face(Face f);
  /// Remove deleted elements for good, compacting every property array in step. Surviving
  /// elements keep their relative order.
  void garbage_collection();

  /// Validate the whole halfedge structure; lists every broken invariant found (up to 100).
  TopologyCheck check_topology() const;

  // ---------------------------------------------------------------- raw access (storage)
  /// Copy the connectivity out as plain arrays (halfedge_prev filled too).
  /// @throws InvalidArgument if the mesh has garbage (call garbage_collection() first)
  MeshConnectivity export_connectivity() const;
  /// Build the elements of an empty mesh from plain connectivity arrays: creates
  /// vertex_halfedge.size() vertices (positions zero, to be filled through positions()),
  /// halfedge_vertex.size() / 2 edges and face_halfedge.size() faces, none deleted. Every
  /// property array already present is resized along. Checks that the arrays have matching
  /// sizes, that every index is in range (or "none" where that is allowed) and that next/prev
  /// are inverse permutations; it does not run the full check_topology().
  /// @param c  the arrays; c.halfedge_prev may be empty, it is then derived from next
  /// @throws InvalidArgument naming the array and element if a check fails, or if the mesh
  ///         already has elements (it is left empty then)
  void import_connectivity(const MeshConnectivity& c);

  // ---------------------------------------------------------------- properties
#define MESHPIPE_PROPS(Kind, kind, container)                                                  \
  template <class T>                                                                           \
  Property<Kind, T> add_##kind##_property(const std::string& name,                             \
                                          const T& def = zero_value<T>()) {                    \
    return Property<Kind, T>(container.add<T>(check_name(name), def));                         \
  }                                                                                            \
  template <class T>                                                                           \
  Property<Kind, T> get_##kind##_property(const std::string& name) const {                     \
    return Property<Kind, T>(container.get<T>(name));                                          \
  }                                                                                            \
  template <class T>                                                                           \
  Property<Kind, T> kind##_property(const std::string& name, const T& def = zero_value<T>()) { \
    return Property<Kind, T>(container.get_or_add<T>(check_name(name), def));                  \
  }                                                                                            \
  template <class T>                                                                           \
  bool has_##kind##_property(const std::string& name) const {                                  \
    return container.get<T>(name) != nullptr;                                                  \
  }                                                                                            \
  bool has_##kind##_property(const std::string& name) const {                                  \
    return container.find(name) != nullptr;                                                    \
  }                                                                                            \
  template <class T>                                                                           \
  bool remove_##kind##_property(const Property<Kind, T>& p) {                                  \
    return p && container.remove(check_name(p.name()));                                        \
  }                                                                                            \
  bool remove_##kind##_property(const std::string& name) {                                     \
    return container.remove(check_name(name));                                                 \
  }                                                                                            \
  /** User-visible property names (internal "mp:" ones hidden). */                             \
  std::vector<std::string> kind##_properties() const {                                         \
    return user_names(container);                                                              \
  }                                                                                            \
  const PropertyContainer& kind##_property_container() const {                                 \
    return container;                                                                          \
  }                                                                                            \
  PropertyContainer& kind##_property_container() {                                             \
    return container;                                                                          \
  }

  MESHPIPE_PROPS(Vertex, vertex, vprops_)
  MESHPIPE_PROPS(Halfedge, halfedge, hprops_)
  MESHPIPE_PROPS(Edge, edge, eprops_)
  MESHPIPE_PROPS(Face, face, fprops_)
#undef MESHPIPE_PROPS

  /// What the source file carried besides geometry (comments, layout of its columns...).
  FileMetadata& metadata() {
    return metadata_;
  }
  const FileMetadata& metadata() const {
    return metadata_;
  }

 private:
  struct VConn {
    uint32_t halfedge = Handle::kInvalidIndex;
  };
  struct HConn {
    uint32_t vertex = Handle::kInvalidIndex;
    uint32_t next = Handle::kInvalidIndex;
    uint32_t prev = Handle::kInvalidIndex;
    uint32_t face = Handle::kInvalidIndex;
  };
  struct FConn {
    uint32_t halfedge = Handle::kInvalidIndex;
  };

  template <class H>
  Range<H> range(size_t n) const {
    return {Iterator<H>(this, 0, static_cast<uint32_t>(n)),
            Iterator<H>(this, static_cast<uint32_t>(n), static_cast<uint32_t>(n))};
  }
  Vertex vh(uint32_t i) const {
    return Vertex(chunk_id_, i);
  }
  Halfedge hh(uint32_t i) const {
    return Halfedge(chunk_id_, i);
  }
  Face fh(uint32_t i) const {
    return Face(chunk_id_, i);
  }

  void set_halfedge(Vertex v, Halfedge h) {
    vconn_[v.idx()].halfedge = h.idx();
  }
  void set_halfedge(Face f, Halfedge h) {
    fconn_[f.idx()].halfedge = h.idx();
  }
  void set_vertex(Halfedge h, Vertex v) {
    hconn_[h.idx()].vertex = v.idx();
  }
  void set_face(Halfedge h, Face f) {
    hconn_[h.idx()].face = f.idx();
  }
  void set_next_halfedge(Halfedge h, Halfedge n) {
    hconn_[h.idx()].next = n.idx();
    hconn_[n.idx()].prev = h.idx();
  }
  Halfedge new_edge(Vertex start, Vertex end);
  Face new_face();
  void adjust_outgoing_halfedge(Vertex v);
  void bind_internal();
  static const std::string& check_name(const std::string& name);
  static std::vector<std::string> user_names(const PropertyContainer& c);

  static uint64_t new_uid();

  uint32_t chunk_id_;
  uint64_t uid_ = new_uid(), edits_ = 0, renumberings_ = 0;
  PropertyContainer vprops_, hprops_, eprops_, fprops_;
  VertexProperty<Vec3> points_;
  Property<Vertex, VConn> vconn_;
  Property<Halfedge, HConn> hconn_;
  Property<Face, FConn> fconn_;
  Property<Vertex, uint8_t> vdeleted_;
  Property<Edge, uint8_t> edeleted_;
  Property<Face, uint8_t> fdeleted_;
  size_t deleted_vertices_ = 0, deleted_edges_ = 0, deleted_faces_ = 0;
  bool has_garbage_ = false;
  Precision precision_ = Precision::Float32;
  FileMetadata metadata_;
  // Scratch of add_face, kept to avoid allocations.
  std::vector<Halfedge> af_halfedges_;
  std::vector<uint8_t> af_is_new_, af_needs_adjust_;
  std::vector<std::pair<Halfedge, Halfedge>> af_next_cache_;
};

template <class T, int Mode>
T HalfedgeMesh::Circulator<T, Mode>::operator*() const {
  if constexpr (Mode == 0)
    return m_->to_vertex(h_);
  else if constexpr (Mode == 1 || Mode == 4)
    return h_;
  else if constexpr (Mode == 2)
    return m_->face(h_);
  else
    return m_->to_vertex(h_);
}

}  // namespace meshpipe
