// What the binding files of the chunked API share: progress bars and Ctrl-C for long calls, a
// Mesh or ChunkedMesh lent to the chunked operations (with_mesh), and the Python Selection
// object with its freshness checks.
#pragma once

#include <pybind11/numpy.h>
#include <unistd.h>

#include <cstdlib>
#include <memory>
#include <string>

#include "bind.h"
#include "bind_chunked.h"
#include "bind_guard.h"
#include "core/selection.h"
#include "ooc/seam_index.h"

namespace meshpipe::python {

// ------------------------------------------------------------------ progress

/// A tqdm bar (when wanted) and Ctrl-C checks for one long call.
class PyProgress {
 public:
  PyProgress(const char* desc, bool store) {
    const char* env = std::getenv("MESHPIPE_PROGRESS");
    const bool off = env && std::string(env) == "0";
    if (store && !off && ::isatty(2)) {
      try {
        py::object tqdm = py::module_::import("tqdm").attr("tqdm");
        bar_ = tqdm(py::arg("total") = 1000, py::arg("desc") = desc, py::arg("leave") = false,
                    py::arg("unit") = "‰");
      } catch (py::error_already_set&) {
        PyErr_Clear();  // no tqdm: no bar, Ctrl-C still works
      }
    }
  }
  ~PyProgress() {
    if (bar_) {
      py::gil_scoped_acquire gil;
      try {
        bar_.attr("close")();
      } catch (py::error_already_set&) {
        PyErr_Clear();
      }
      bar_ = py::object();
    }
  }
  ProgressFn fn() {
    return [this](double f) {
      py::gil_scoped_acquire gil;
      if (PyErr_CheckSignals() != 0) {
        PyErr_Clear();
        return false;  // becomes Cancelled -> KeyboardInterrupt
      }
      if (bar_) {
        const long n = static_cast<long>(f * 1000);
        if (n > shown_) {
          bar_.attr("update")(n - shown_);
          shown_ = n;
        }
      }
      return true;
    };
  }

 private:
  py::object bar_;
  long shown_ = 0;
};

// ------------------------------------------------------------------ mesh access

inline bool is_chunked(py::handle self) {
  return py::isinstance<PyChunked>(self);
}

/// Runs fn(ChunkedMesh&) on a Mesh or ChunkedMesh, with the GIL released if `nogil`, as
/// operation `what` using the mesh as `use` says. An in-memory Mesh is lent to the operation
/// (moved out of the Python object meanwhile), so it is always used alone.
template <class Fn>
auto with_mesh(py::handle self, const char* what, Use use, bool nogil, Fn&& fn)
    -> decltype(fn(std::declval<ChunkedMesh&>())) {
  if (is_chunked(self)) {
    std::shared_ptr<ChunkedMesh> m = self.cast<PyChunked&>().mesh;
    MeshUse guard(m.get(), what, use);
    if (nogil) {
      py::gil_scoped_release release;
      return fn(*m);
    }
    return fn(*m);
  }
  if (!py::isinstance<HalfedgeMesh>(self))
    throw py::type_error(std::string(what) + ": a Mesh or ChunkedMesh is expected, not " +
                         std::string(py::str(py::type::of(self).attr("__name__"))));
  HalfedgeMesh& hm = self.cast<HalfedgeMesh&>();
  if (hm.chunk_id() != 0) throw py::value_error("a Mesh of chunk id 0 is expected");
  MeshUse guard(&hm, what, Use::Write);
  ChunkedMesh::Borrowed b(hm);
  if (nogil) {
    py::gil_scoped_release release;
    return fn(*b);
  }
  return fn(*b);
}

/// Which mesh, and which version of it: what a selection must still match to be used.
struct MeshVersion {
  const void* key = nullptr;
  uint64_t uid = 0, version = 0;
  bool operator==(const MeshVersion& o) const {
    return key == o.key && uid == o.uid && version == o.version;
  }
};

inline MeshVersion version_of(py::handle self) {
  if (is_chunked(self)) {
    const ChunkedMesh* m = self.cast<PyChunked&>().mesh.get();
    return {m, reinterpret_cast<uintptr_t>(m), m->epoch()};
  }
  const HalfedgeMesh& hm = self.cast<const HalfedgeMesh&>();
  return {&hm, hm.uid(), hm.edits()};
}

// ------------------------------------------------------------------ selections

struct PySelection {
  Selection sel;
  std::shared_ptr<const SeamIndex> index;
  py::object mesh;      // the Mesh or ChunkedMesh it belongs to
  MeshVersion version;  // of `mesh` when the selection was made
};

/// `s`, after checking that its mesh has not changed since it was made (ValueError).
inline PySelection& fresh(PySelection& s, const char* what) {
  if (!(version_of(s.mesh) == s.version))
    throw py::value_error(std::string(what) +
                          ": the selection was made before the mesh changed (delete, simplify, "
                          "add_*, garbage_collection...): make it again");
  return s;
}
inline const PySelection& fresh(const PySelection& s, const char* what) {
  return fresh(const_cast<PySelection&>(s), what);
}

/// `s`, after checking that it belongs to `self` (the very object: a selection of another Mesh
/// or ChunkedMesh, even of the same store, is refused) and is fresh.
inline PySelection& ours(py::handle self, PySelection& s, const char* what) {
  if (!s.mesh.is(self))
    throw py::value_error(std::string(what) + ": the selection belongs to another mesh (" +
                          std::string(py::repr(s.mesh)) +
                          "); use a selection of this one (Selection.save / load_selection "
                          "carry one over to the same mesh opened again)");
  return fresh(s, what);
}
template <int K>
struct PySel : PySelection {};

inline py::object wrap(Selection s, std::shared_ptr<const SeamIndex> ix, py::object mesh,
                       MeshVersion v) {
  PySelection p{std::move(s), std::move(ix), std::move(mesh), v};
  switch (p.sel.kind()) {
    case ElementKind::Vertex:
      return py::cast(PySel<0>{std::move(p)});
    case ElementKind::Halfedge:
      return py::cast(PySel<1>{std::move(p)});
    case ElementKind::Edge:
      return py::cast(PySel<2>{std::move(p)});
    default:
      return py::cast(PySel<3>{std::move(p)});
  }
}

/// Runs fn(mesh) -> Selection as operation `what` (reading the mesh) and wraps the result
/// with the mesh's current index and version.
template <class Fn>
inline py::object make_selection(py::object self, const char* what, bool nogil, Fn&& fn) {
  std::shared_ptr<const SeamIndex> ix;
  Selection s = with_mesh(self, what, Use::Read, nogil, [&](ChunkedMesh& m) {
    Selection r = fn(m);
    ix = m.seam_index();
    return r;
  });
  return wrap(std::move(s), std::move(ix), self, version_of(self));
}

inline const char* kind_lower(ElementKind k) {
  static const char* n[] = {"vertex", "halfedge", "edge", "face"};
  return n[int(k)];
}

inline Handle handle_of(py::handle h, ElementKind k) {
  switch (k) {
    case ElementKind::Vertex:
      if (py::isinstance<Vertex>(h)) return h.cast<Vertex>();
      break;
    case ElementKind::Halfedge:
      if (py::isinstance<Halfedge>(h)) return h.cast<Halfedge>();
      break;
    case ElementKind::Edge:
      if (py::isinstance<Edge>(h)) return h.cast<Edge>();
      break;
    case ElementKind::Face:
      if (py::isinstance<Face>(h)) return h.cast<Face>();
      break;
  }
  throw py::type_error(std::string("expected a ") + element_kind_name(k) + " handle, got " +
                       py::str(py::type::of(h)).cast<std::string>());
}

inline py::object typed_handle(Handle h, ElementKind k) {
  switch (k) {
    case ElementKind::Vertex:
      return py::cast(Vertex(h.id()));
    case ElementKind::Halfedge:
      return py::cast(Halfedge(h.id()));
    case ElementKind::Edge:
      return py::cast(Edge(h.id()));
    default:
      return py::cast(Face(h.id()));
  }
}

}  // namespace meshpipe::python
