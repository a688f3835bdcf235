// Shared declarations of the _meshpipe extension: one bind_* function per binding file, and the
// handle checks every mesh binding uses so that a bad handle raises instead of crashing.
//
// Every translation unit of the module includes this header (and so sees the same set of
// pybind11 casters: stl.h is in, eigen.h is deliberately NOT used anywhere, because Vec2/3/4
// are bound as Python classes).
#pragma once

#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <string>

#include "core/halfedge_mesh.h"

namespace meshpipe::python {

namespace py = pybind11;

using MeshClass = py::class_<HalfedgeMesh>;

void bind_exceptions(py::module_& m);
void bind_vec(py::module_& m);
void bind_camera(py::module_& m);
void bind_handles(py::module_& m);
MeshClass bind_mesh(py::module_& m);
void bind_scalar_properties(py::module_& m, MeshClass& mesh);
void bind_vec_properties(py::module_& m, MeshClass& mesh);
void bind_io(py::module_& m, MeshClass& mesh);
void bind_chunked(py::module_& m, MeshClass& mesh);

/// The BuildReport as a dict (field name -> count; faces_by_arity as {"triangles", "quads",
/// "polygons"}; arity_counts as {arity: count}).
py::dict build_report_dict(const BuildReport& r);

/// Compile-time facts about an element kind.
template <class H>
struct KindName;
template <>
struct KindName<Vertex> {
  static constexpr const char* lower = "vertex";
  static constexpr const char* title = "Vertex";
  static constexpr const char* plural = "vertices";
  static size_t size(const HalfedgeMesh& m) { return m.vertices_size(); }
};
template <>
struct KindName<Halfedge> {
  static constexpr const char* lower = "halfedge";
  static constexpr const char* title = "Halfedge";
  static constexpr const char* plural = "halfedges";
  static size_t size(const HalfedgeMesh& m) { return m.halfedges_size(); }
};
template <>
struct KindName<Edge> {
  static constexpr const char* lower = "edge";
  static constexpr const char* title = "Edge";
  static constexpr const char* plural = "edges";
  static size_t size(const HalfedgeMesh& m) { return m.edges_size(); }
};
template <>
struct KindName<Face> {
  static constexpr const char* lower = "face";
  static constexpr const char* title = "Face";
  static constexpr const char* plural = "faces";
  static size_t size(const HalfedgeMesh& m) { return m.faces_size(); }
};

/// "Vertex(12)" (or "Vertex(3:12)" for a handle of chunk 3, "Vertex(-1)" if invalid).
template <class H>
std::string handle_repr(H h) {
  std::string s = KindName<H>::title;
  s += '(';
  if (h.chunk() != 0 && h.is_valid()) s += std::to_string(h.chunk()) + ":";
  s += h.is_valid() ? std::to_string(h.idx()) : std::string("-1");
  return s + ')';
}

/// Raises Busy (ValueError) if an operation that conflicts with the call `what` runs on `mesh`
/// (see bind_guard.h).
void check_idle(const void* mesh, const char* what, bool write);

/// Raise IndexError unless `h` indexes an element of `m` (deleted ones included), ValueError
/// if an operation is changing `m`.
template <class H>
void check(const HalfedgeMesh& m, H h) {
  check_idle(&m, "this call", false);
  if (!m.is_valid(h))
    throw py::index_error(handle_repr(h) + " is not an element of this mesh (" +
                          std::to_string(KindName<H>::size(m)) + " " + KindName<H>::plural + ")");
}

/// check(), and raise ValueError if `h` is deleted (for queries that walk the connectivity,
/// which a deleted element no longer has).
template <class H>
void check_live(const HalfedgeMesh& m, H h) {
  check(m, h);
  if (m.is_deleted(h)) throw py::value_error(handle_repr(h) + " is deleted");
}

}  // namespace meshpipe::python
