// Element handles Vertex, Halfedge, Edge, Face.
#include "bind.h"

namespace meshpipe::python {

namespace {

template <class H>
void bind_handle(py::module_& m, const char* doc) {
  py::class_<H> c(m, KindName<H>::title, doc);
  c.def(py::init([](int64_t idx) {
          if (idx < 0) return H();
          if (idx >= static_cast<int64_t>(Handle::kInvalidIndex))
            throw py::value_error("handle index out of range: " + std::to_string(idx));
          return H(0u, static_cast<uint32_t>(idx));
        }),
        py::arg("idx") = -1, "Handle of element `idx` of an in-memory mesh; negative = invalid.");
  c.def(
      "idx", [](const H& h) -> int64_t { return h.is_valid() ? int64_t(h.idx()) : -1; },
      "Index of the element in its mesh (-1 for an invalid handle).");
  c.def("is_valid", &H::is_valid, "False for the invalid handle (idx() == -1).");
  c.def("chunk", &H::chunk, "Chunk id (0 for an in-memory mesh).");
  c.def(
      "__eq__", [](const H& a, const H& b) { return a == b; }, py::is_operator(),
      "Same element (same chunk and index).");
  c.def(
      "__ne__", [](const H& a, const H& b) { return a != b; }, py::is_operator(), "Not __eq__.");
  c.def(
      "__lt__", [](const H& a, const H& b) { return a < b; }, py::is_operator(),
      "Order by (chunk, index), for sorting.");
  c.def(
      "__hash__", [](const H& h) { return std::hash<H>()(h); }, "Hash of the 64-bit id.");
  c.def("__repr__", &handle_repr<H>, "\"Vertex(12)\"; \"Vertex(-1)\" if invalid.");
  c.def(py::pickle([](const H& h) { return h.id(); }, [](uint64_t id) { return H(id); }));
}

}  // namespace

void bind_handles(py::module_& m) {
  bind_handle<Vertex>(m, "Handle of a mesh vertex. Vertex(i) refers to vertex i.");
  bind_handle<Halfedge>(
      m, "Handle of a halfedge. The halfedges of edge e are 2e and 2e+1 (opposite = h ^ 1).");
  bind_handle<Edge>(m, "Handle of an (undirected) edge.");
  bind_handle<Face>(m, "Handle of a face.");
}

}  // namespace meshpipe::python
