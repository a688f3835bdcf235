// ChunkedMesh (a store opened with mp.open), the Selection classes, volumes, and the selection
// API shared by Mesh and ChunkedMesh: builders, conversions, topology operators, components
// and deletion. Both mesh classes answer the same calls with the same results; an in-memory
// Mesh is lent to the chunked operations without a copy (ChunkedMesh::Borrowed).
//
// The GIL is released in every call that loops over chunks without calling back into Python;
// on a store, long calls show a tqdm progress bar when stderr is a terminal (set
// MESHPIPE_PROGRESS=0 to turn it off) and Ctrl-C cancels them (KeyboardInterrupt).
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/stl/filesystem.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include "bind.h"
#include "bind_chunked.h"
#include "bind_guard.h"
#include "ooc/chunk_cache.h"
#include "ooc/export.h"
#include "ooc/importer.h"
#include "ops/compare.h"
#include "ops/components.h"
#include "ops/delete_elements.h"
#include "ops/mesh_info.h"
#include "ops/select.h"
#include "ops/select_convert.h"
#include "ops/simplify.h"
#include "ops/simplify_file.h"

namespace meshpipe::python {

namespace {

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

bool is_chunked(py::handle self) {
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

MeshVersion version_of(py::handle self) {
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
PySelection& fresh(PySelection& s, const char* what) {
  if (!(version_of(s.mesh) == s.version))
    throw py::value_error(std::string(what) +
                          ": the selection was made before the mesh changed (delete, simplify, "
                          "add_*, garbage_collection...): make it again");
  return s;
}
const PySelection& fresh(const PySelection& s, const char* what) {
  return fresh(const_cast<PySelection&>(s), what);
}

/// `s`, after checking that it belongs to `self` (the very object: a selection of another Mesh
/// or ChunkedMesh, even of the same store, is refused) and is fresh.
PySelection& ours(py::handle self, PySelection& s, const char* what) {
  if (!s.mesh.is(self))
    throw py::value_error(std::string(what) + ": the selection belongs to another mesh (" +
                          std::string(py::repr(s.mesh)) +
                          "); use a selection of this one (Selection.save / load_selection "
                          "carry one over to the same mesh opened again)");
  return fresh(s, what);
}
template <int K>
struct PySel : PySelection {};

py::object wrap(Selection s, std::shared_ptr<const SeamIndex> ix, py::object mesh, MeshVersion v) {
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
py::object make_selection(py::object self, const char* what, bool nogil, Fn&& fn) {
  std::shared_ptr<const SeamIndex> ix;
  Selection s = with_mesh(self, what, Use::Read, nogil, [&](ChunkedMesh& m) {
    Selection r = fn(m);
    ix = m.seam_index();
    return r;
  });
  return wrap(std::move(s), std::move(ix), self, version_of(self));
}

const char* kind_lower(ElementKind k) {
  static const char* n[] = {"vertex", "halfedge", "edge", "face"};
  return n[int(k)];
}

Handle handle_of(py::handle h, ElementKind k) {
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

py::object typed_handle(Handle h, ElementKind k) {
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

PySelection& other_of(PySelection& self, PySelection& o, const char* what) {
  fresh(self, what);
  fresh(o, what);
  if (!o.mesh.is(self.mesh))
    throw py::value_error(std::string(what) + ": the selections belong to different meshes");
  if (o.sel.kind() != self.sel.kind())
    throw py::value_error(std::string(what) + ": a " + element_kind_name(o.sel.kind()) +
                          "Selection cannot be combined with a " +
                          element_kind_name(self.sel.kind()) + "Selection");
  if (!o.sel.bits().same_layout(self.sel.bits()))
    throw py::value_error(std::string(what) +
                          ": the selections belong to different meshes, or "
                          "one was made before the mesh changed");
  return o;
}

/// The mesh for grow/shrink/flood: the argument if given (a mesh), else the selection's own.
py::object mesh_arg(PySelection& s, py::object mesh) {
  if (mesh.is_none()) return s.mesh;
  if (!is_chunked(mesh) && !py::isinstance<HalfedgeMesh>(mesh))
    throw py::type_error("grow/shrink/flood: mesh must be a Mesh or ChunkedMesh, not " +
                         std::string(py::str(py::type::of(mesh).attr("__name__"))));
  ours(mesh, s, "grow/shrink/flood");
  return mesh;
}

void select_elements(PySelection& s, py::object elements, bool value) {
  fresh(s, value ? "select" : "deselect");
  const ElementKind k = s.sel.kind();
  std::vector<Handle> hs;
  if (py::isinstance<Vertex>(elements) || py::isinstance<Halfedge>(elements) ||
      py::isinstance<Edge>(elements) || py::isinstance<Face>(elements)) {
    hs.push_back(handle_of(elements, k));
  } else {
    for (py::handle h : elements) hs.push_back(handle_of(h, k));
  }
  // check every handle first: a bad one changes nothing
  for (Handle h : hs)
    if (!h.is_valid() || h.chunk() >= s.index->n_chunks() ||
        h.idx() >= s.index->layout(k)[h.chunk()])
      throw py::index_error(std::string(element_kind_name(k)) + "(" + std::to_string(h.chunk()) +
                            ":" + std::to_string(h.idx()) + ") is not an element of this mesh");
  for (Handle h : hs) set_selected(*s.index, s.sel, h, value);
}

/// Every chunk's mask concatenated (layout order), as a numpy bool array.
py::array_t<bool> to_numpy(const PySelection& s, py::object chunk) {
  const ChunkedBitset& b = fresh(s, "to_numpy").sel.bits();
  if (!chunk.is_none()) {
    const uint32_t c = chunk.cast<uint32_t>();
    if (c >= b.n_chunks()) throw py::index_error("no chunk " + std::to_string(c));
    py::array_t<bool> out(static_cast<py::ssize_t>(b.chunk_size(c)));
    b.to_mask(c, reinterpret_cast<uint8_t*>(out.mutable_data()));
    return out;
  }
  py::array_t<bool> out(static_cast<py::ssize_t>(b.size()));
  uint8_t* p = reinterpret_cast<uint8_t*>(out.mutable_data());
  for (uint32_t c = 0; c < b.n_chunks(); ++c) {
    b.to_mask(c, p);
    p += b.chunk_size(c);
  }
  return out;
}

void from_numpy(PySelection& s, py::object mask, py::object chunk) {
  fresh(s, "from_numpy");
  py::array given = py::array::ensure(mask);
  if (!given || given.dtype().kind() != 'b')
    throw py::type_error("from_numpy: a boolean array is expected, not " +
                         (given ? "one of dtype " + std::string(py::str(given.dtype()))
                                : std::string(py::str(py::type::of(mask).attr("__name__")))));
  auto a = py::array_t<uint8_t, py::array::c_style | py::array::forcecast>::ensure(given);
  if (!a || a.ndim() != 1) throw py::value_error("from_numpy: a 1-d boolean array is expected");
  ChunkedBitset& b = s.sel.bits();
  const uint8_t* p = a.data();
  const uint64_t n = static_cast<uint64_t>(a.shape(0));
  if (!chunk.is_none()) {
    const uint32_t c = chunk.cast<uint32_t>();
    if (c >= b.n_chunks()) throw py::index_error("no chunk " + std::to_string(c));
    if (n != b.chunk_size(c))
      throw py::value_error("from_numpy: chunk " + std::to_string(c) + " has " +
                            std::to_string(b.chunk_size(c)) + " elements, the mask " +
                            std::to_string(n));
    b.from_mask(c, p, n);
  } else {
    if (n != b.size())
      throw py::value_error("from_numpy: the mesh has " + std::to_string(b.size()) +
                            " elements of this kind (storage order), the mask " +
                            std::to_string(n));
    for (uint32_t c = 0; c < b.n_chunks(); ++c) {
      b.from_mask(c, p, b.chunk_size(c));
      p += b.chunk_size(c);
    }
  }
  sync_copies(*s.index, s.sel, CopyRule::Owner);
}

template <int K>
void bind_selection_kind(py::module_& m, const char* name) {
  const std::string doc =
      std::string("A selection of ") + kind_lower(ElementKind(K)) + " elements (see Selection).";
  py::class_<PySel<K>, PySelection>(m, name, doc.c_str());
}

void bind_selection(py::module_& m) {
  py::class_<PySelection> c(
      m, "Selection",
      "Base class of VertexSelection, HalfedgeSelection, EdgeSelection and FaceSelection.\n"
      "A chunked bitset over the elements of one mesh (Mesh or ChunkedMesh): uniform chunks\n"
      "take a few bytes, counts and Boolean operators work chunk by chunk in parallel.\n"
      "In-place operators (select, grow, invert, combine...) return the selection itself, so\n"
      "calls chain: mesh.select_boundary_vertices().invert().\n"
      "A selection belongs to the connectivity it was made for: after a deletion make it again\n"
      "(using a stale one raises ValueError).");
  c.def(
      "n_selected",
      [](const PySelection& s) { return count_selected(*s.index, fresh(s, "n_selected").sel); },
      "Number of selected elements (each seam vertex or border edge once).");
  c.def("__len__",
        [](const PySelection& s) { return count_selected(*s.index, fresh(s, "len").sel); });
  c.def("__bool__", [](const PySelection& s) { return !fresh(s, "bool").sel.bits().none(); });
  c.def(
      "__repr__",
      [](const PySelection& s) {
        if (!(version_of(s.mesh) == s.version))
          return std::string(element_kind_name(s.sel.kind())) +
                 "Selection (stale: made before its mesh changed)";
        return std::string(element_kind_name(s.sel.kind())) + "Selection (" +
               std::to_string(count_selected(*s.index, s.sel)) + ")";
      },
      "\"VertexSelection (27463)\" (\"... (stale: ...)\" once its mesh changed).");
  c.def_property_readonly(
      "kind", [](const PySelection& s) { return kind_lower(s.sel.kind()); },
      "\"vertex\", \"halfedge\", \"edge\" or \"face\".");
  c.def_property_readonly(
      "mesh", [](const PySelection& s) { return s.mesh; }, "The mesh this selection is of.");
  c.def(
      "selected",
      [](const PySelection& s) {
        py::list out;
        for (Handle h : selected_handles(*s.index, fresh(s, "selected").sel))
          out.append(typed_handle(h, s.sel.kind()));
        return out;
      },
      "The selected elements as handles (a list, by chunk then index; each element once).");
  c.def(
      "__iter__",
      [](const PySelection& s) {
        py::list out;
        for (Handle h : selected_handles(*s.index, fresh(s, "iter").sel))
          out.append(typed_handle(h, s.sel.kind()));
        return py::iter(out);
      },
      "Iterate the selected elements.");
  c.def(
      "is_selected",
      [](const PySelection& s, py::object h) {
        fresh(s, "is_selected");
        Handle x = handle_of(h, s.sel.kind());
        if (!x.is_valid() || x.chunk() >= s.index->n_chunks() ||
            x.idx() >= s.index->layout(s.sel.kind())[x.chunk()])
          throw py::index_error(py::repr(h).cast<std::string>() +
                                " is not an element of this mesh");
        return s.sel.bits().test(x.chunk(), x.idx());
      },
      py::arg("element"), "True if the element is selected.");
  c.def(
      "select",
      [](py::object self, py::object elements) {
        select_elements(self.cast<PySelection&>(), elements, true);
        return self;
      },
      py::arg("elements"),
      "Select one element or every element of an iterable of handles (all are checked first:\n"
      "a bad handle raises IndexError and changes nothing). Returns the selection.");
  c.def(
      "deselect",
      [](py::object self, py::object elements) {
        select_elements(self.cast<PySelection&>(), elements, false);
        return self;
      },
      py::arg("elements"), "Deselect one element or an iterable of them. Returns the selection.");
  c.def(
      "clear",
      [](py::object self) {
        fresh(self.cast<PySelection&>(), "clear").sel.clear();
        return self;
      },
      "Deselect everything. Returns the selection.");
  c.def(
      "invert",
      [](py::object self) {
        PySelection& s = fresh(self.cast<PySelection&>(), "invert");
        invert_selection(*s.index, s.sel);
        return self;
      },
      "Select exactly the elements that were not selected. Returns the selection.");
  c.def(
      "combine",
      [](py::object self, PySelection& o) {
        PySelection& s = self.cast<PySelection&>();
        s.sel.combine(other_of(s, o, "combine").sel);
        return self;
      },
      py::arg("selection"), "Union in place (self |= selection). Returns the selection.");
  c.def(
      "intersect",
      [](py::object self, PySelection& o) {
        PySelection& s = self.cast<PySelection&>();
        s.sel.intersect(other_of(s, o, "intersect").sel);
        return self;
      },
      py::arg("selection"), "Intersection in place (self &= selection). Returns the selection.");
  c.def(
      "subtract",
      [](py::object self, PySelection& o) {
        PySelection& s = self.cast<PySelection&>();
        s.sel.subtract(other_of(s, o, "subtract").sel);
        return self;
      },
      py::arg("selection"), "Difference in place (self -= selection). Returns the selection.");
  auto topo = [](const char* name, const char* doc, int op) {
    return std::make_tuple(name, doc, op);
  };
  for (auto [name, doc, op] :
       {topo("grow",
             "grow(mesh=None, steps=1): add every element sharing a vertex with a selected one\n"
             "(vertices: the neighbours), `steps` times, across chunk seams. `mesh` defaults to\n"
             "the selection's mesh; grow(3) is grow(steps=3). Returns the selection.",
             0),
        topo("shrink",
             "shrink(mesh=None, steps=1): remove every selected element sharing a vertex with\n"
             "an unselected one, `steps` times. Returns the selection.",
             1)}) {
    c.def(
        name,
        [op](py::object self, py::object mesh, unsigned steps) {
          PySelection& s = fresh(self.cast<PySelection&>(), op == 0 ? "grow" : "shrink");
          if (py::isinstance<py::int_>(mesh)) {
            steps = mesh.cast<unsigned>();
            mesh = py::none();
          }
          py::object target = mesh_arg(s, mesh);
          PyProgress progress(op == 0 ? "grow" : "shrink", is_chunked(target));
          ProgressFn p = progress.fn();
          with_mesh(target, op == 0 ? "grow" : "shrink", Use::Read, true, [&](ChunkedMesh& m) {
            if (op == 0)
              grow_selection(m, s.sel, steps, p);
            else
              shrink_selection(m, s.sel, steps, p);
            return 0;
          });
          return self;
        },
        py::arg("mesh") = py::none(), py::arg("steps") = 1, doc);
  }
  c.def(
      "flood",
      [](py::object self, py::object mesh) {
        PySelection& s = fresh(self.cast<PySelection&>(), "flood");
        py::object target = mesh_arg(s, mesh);
        PyProgress progress("flood", is_chunked(target));
        ProgressFn p = progress.fn();
        with_mesh(target, "flood", Use::Read, true, [&](ChunkedMesh& m) {
          flood_selection(m, s.sel, p);
          return 0;
        });
        return self;
      },
      py::arg("mesh") = py::none(),
      "Grow to the whole connected component of every selected element (across chunks).\n"
      "Returns the selection.");
  c.def(
      "copy",
      [](const PySelection& s) {
        fresh(s, "copy");
        return wrap(s.sel, s.index, s.mesh, s.version);
      },
      "An independent copy.");
  c.def("__copy__", [](const PySelection& s) {
    fresh(s, "copy");
    return wrap(s.sel, s.index, s.mesh, s.version);
  });
  c.def(
      "__eq__",
      [](const PySelection& a, const PySelection& b) {
        return a.mesh.is(b.mesh) && fresh(a, "==").sel == fresh(b, "==").sel;
      },
      py::is_operator(), "Same kind, same mesh layout, same elements.");
  c.def("to_numpy", &to_numpy, py::arg("chunk") = py::none(),
        "The selection as a numpy bool array over element indices: of one chunk, or of every\n"
        "chunk one after the other (storage order; for a Mesh simply index order). Seam copies\n"
        "carry the same value.");
  c.def(
      "from_numpy",
      [](py::object self, py::object mask, py::object chunk) {
        from_numpy(self.cast<PySelection&>(), mask, chunk);
        return self;
      },
      py::arg("mask"), py::arg("chunk") = py::none(),
      "Set the selection from a bool array laid out as to_numpy() gives it (seam copies take\n"
      "their owner's value). Returns the selection.");
  c.def(
      "save",
      [](const PySelection& s, const std::string& path) {
        const std::vector<uint8_t> b = selection_to_bytes(fresh(s, "save").sel);
        FILE* f = std::fopen(path.c_str(), "wb");
        if (!f) throw IoError(path + ": cannot create: " + std::strerror(errno));
        const bool ok = std::fwrite(b.data(), 1, b.size(), f) == b.size();
        if (std::fclose(f) != 0 || !ok) throw IoError(path + ": write failed");
      },
      py::arg("path"),
      "Write the selection to a file; mesh.load_selection(path) reads it back on the same mesh\n"
      "(or on the same scan loaded again). A store keeps selections by name: see\n"
      "ChunkedMesh.save_selection.");
  c.def(
      "memory_bytes", [](const PySelection& s) { return s.sel.bits().memory_bytes(); },
      "Bytes the bitset holds.");
  bind_selection_kind<0>(m, "VertexSelection");
  bind_selection_kind<1>(m, "HalfedgeSelection");
  bind_selection_kind<2>(m, "EdgeSelection");
  bind_selection_kind<3>(m, "FaceSelection");
}

// ------------------------------------------------------------------ predicate arrays

/// The array a select_*_where predicate gets for one chunk: vertex positions (a read-only view,
/// no copy), or the centroids of faces / midpoints of edges and halfedges (computed).
py::array predicate_array(const HalfedgeMesh& m, ElementKind k) {
  if (k == ElementKind::Vertex) {
    auto pts = m.get_vertex_property<Vec3>("mp:point").array();
    const auto& v = m.positions();
    return export_view(pts, py::dtype::of<double>(),
                       {static_cast<py::ssize_t>(v.size()), py::ssize_t(3)},
                       {static_cast<py::ssize_t>(sizeof(Vec3)), py::ssize_t(sizeof(double))},
                       v.empty() ? nullptr : v.data()->data(), false);
  }
  const size_t n = detail::storage_size(m, k);
  py::array_t<double> out({static_cast<py::ssize_t>(n), py::ssize_t(3)});
  double* o = out.mutable_data();
  std::fill(o, o + 3 * n, std::numeric_limits<double>::quiet_NaN());
  auto put = [&](size_t i, const Vec3& p) {
    o[3 * i] = p.x(), o[3 * i + 1] = p.y(), o[3 * i + 2] = p.z();
  };
  if (k == ElementKind::Face) {
    for (Face f : m.faces()) {
      Vec3 c = Vec3::Zero();
      int n_v = 0;
      for (Vertex v : m.vertices(f)) c += m.position(v), ++n_v;
      put(f.idx(), c / n_v);
    }
  } else if (k == ElementKind::Edge) {
    for (Edge e : m.edges()) {
      const Halfedge h = m.halfedge(e, 0);
      put(e.idx(), 0.5 * (m.position(m.from_vertex(h)) + m.position(m.to_vertex(h))));
    }
  } else {
    for (Halfedge h : m.halfedges())
      put(h.idx(), 0.5 * (m.position(m.from_vertex(h)) + m.position(m.to_vertex(h))));
  }
  return std::move(out);
}

// ------------------------------------------------------------------ the shared mesh API

Volume volume_of(py::handle v) {
  if (py::isinstance<Volume>(v)) return v.cast<Volume>();
  if (py::isinstance<BBox>(v)) return Volume::make_box(v.cast<BBox>());
  throw py::type_error(
      "expected a volume: meshpipe.Box(min, max), meshpipe.Sphere(center, "
      "radius) or a BBox");
}

/// Calls a vectorized predicate on `arg` and copies its n booleans to `mask`.
void predicate_mask(const py::function& fn, py::array arg, size_t n, uint32_t chunk,
                    uint8_t* mask) {
  py::object r = fn(arg);
  py::array a = py::array::ensure(r);  // any sequence numpy takes, in its own dtype
  // Booleans only: a float or int array is most often a forgotten comparison (P[:, 2] instead
  // of P[:, 2] > 0), which a cast would silently turn into "everything but exact zeros".
  if (!a || a.dtype().kind() != 'b')
    throw py::type_error(
        "select_*_where: the predicate must return booleans (e.g. P[:, 2] > 0), not " +
        (a ? "an array of dtype " + std::string(py::str(a.dtype()))
           : std::string(py::str(py::type::of(r).attr("__name__")))) +
        " (chunk " + std::to_string(chunk) + ")");
  if (a.ndim() != 1 || size_t(a.shape(0)) != n)
    throw py::value_error("select_*_where: the predicate must return a boolean array of " +
                          std::to_string(n) + " entries (one per row of its argument) for chunk " +
                          std::to_string(chunk));
  auto b = py::array_t<bool, py::array::c_style>::ensure(a);
  const bool* p = b.data();
  for (size_t i = 0; i < n; ++i) mask[i] = p[i] ? 1 : 0;
}

/// A selection of an in-memory Mesh from a mask over its storage (deleted elements cleared).
py::object from_mask(py::object self, ElementKind k, std::vector<uint8_t>& mask) {
  return make_selection(self, "select", false, [&](ChunkedMesh& m) {
    Selection s = empty_selection(*m.seam_index(), k);
    s.bits().from_mask(0, mask.data(), mask.size());
    return s;
  });
}

template <class Class>
void add_selection_api(Class& c) {
  static const ElementKind kinds[] = {ElementKind::Vertex, ElementKind::Halfedge, ElementKind::Edge,
                                      ElementKind::Face};
  static const char* plural[] = {"vertices", "halfedges", "edges", "faces"};
  for (ElementKind k : kinds) {
    const std::string lo = kind_lower(k), pl = plural[int(k)];
    c.def(("empty_" + lo + "_selection").c_str(),
          [k](py::object self) {
            return make_selection(self, "empty_selection", false, [&](ChunkedMesh& m) {
              return empty_selection(*m.seam_index(), k);
            });
          },
          ("A " + std::string(element_kind_name(k)) + "Selection with nothing selected.").c_str());
    c.def(("select_all_" + pl).c_str(),
          [k](py::object self) {
            return make_selection(self, "select_all", true,
                                  [&](ChunkedMesh& m) { return select_all(*m.seam_index(), k); });
          },
          ("Every " + lo + " (compact: a few bytes per chunk).").c_str());
    c.def(("select_boundary_" + pl).c_str(),
          [k](py::object self) {
            PyProgress progress("select boundary", is_chunked(self));
            ProgressFn p = progress.fn();
            return make_selection(self, "select_boundary", true,
                                  [&](ChunkedMesh& m) { return select_boundary(m, k, p); });
          },
          ("The " + pl +
           " on the true mesh boundary (never chunk seams). Vertices: on a boundary edge, or\n"
           "isolated; faces: with a boundary edge.")
              .c_str());
    c.def(("select_" + pl + "_by_expr").c_str(),
          [k](py::object self, py::function fn) {
            if (!is_chunked(self)) {
              // The Python mesh must stay usable inside the expression: no borrowing here.
              const HalfedgeMesh& hm = self.cast<const HalfedgeMesh&>();
              std::vector<uint8_t> mask(detail::storage_size(hm, k), 0);
              {
                MeshUse use(&hm, "select_by_expr", Use::Read);
                detail::for_each_live(hm, k, [&](uint32_t i) {
                  mask[i] = py::bool_(fn(typed_handle(Handle(0u, i), k))).cast<bool>();
                });
              }
              return from_mask(self, k, mask);
            }
            PyProgress progress("select by expr", true);
            ProgressFn p = progress.fn();
            return make_selection(self, "select_by_expr", false, [&](ChunkedMesh& m) {
              return select_by_expr(
                  m, k, [&](Handle h) { return py::bool_(fn(typed_handle(h, k))).cast<bool>(); },
                  p);
            });
          },
          py::arg("expression"),
          ("The " + pl + " for which expression(" + lo +
           ") is true. Calls Python once per element (each seam copy once): flexible but slow;\n"
           "select_" +
           pl + "_where is the vectorized form.")
              .c_str());
    c.def(("select_" + pl + "_where").c_str(),
          [k](py::object self, py::function fn) {
            if (!is_chunked(self)) {
              const HalfedgeMesh& hm = self.cast<const HalfedgeMesh&>();
              const size_t n = detail::storage_size(hm, k);
              std::vector<uint8_t> mask(n, 0);
              {
                MeshUse use(&hm, "select_where", Use::Read);
                predicate_mask(fn, predicate_array(hm, k), n, 0, mask.data());
              }
              return from_mask(self, k, mask);
            }
            PyProgress progress("select where", true);
            ProgressFn p = progress.fn();
            return make_selection(self, "select_where", true, [&](ChunkedMesh& m) {
              return select_where(
                  m, k,
                  [&](const Chunk& ch, uint8_t* mask) {
                    py::gil_scoped_acquire gil;
                    predicate_mask(fn, predicate_array(ch.mesh, k),
                                   detail::storage_size(ch.mesh, k), ch.id, mask);
                  },
                  true, p);  // chunks load in parallel; the GIL serializes the calls
            });
          },
          py::arg("predicate"),
          ("The " + pl +
           " chosen by a vectorized predicate, called once per chunk (in any order, one call at a\n"
           "time) with an (n, 3) float64\n"
           "array and returning n booleans: " +
           (k == ElementKind::Vertex ? std::string("the positions (a read-only view, no copy)")
            : k == ElementKind::Face ? std::string("the face centroids")
                                     : std::string("the midpoints")) +
           ". Rows of deleted elements are NaN. Example:\n"
           "  mesh.select_" +
           pl + "_where(lambda P: np.linalg.norm(P, axis=1) < 0.15)")
              .c_str());
    c.def(("select_" + pl + "_inside").c_str(),
          [k](py::object self, py::object volume) {
            const Volume v = volume_of(volume);
            PyProgress progress("select inside", is_chunked(self));
            ProgressFn p = progress.fn();
            return make_selection(self, "select_inside", true,
                                  [&](ChunkedMesh& m) { return select_inside(m, k, v, p); });
          },
          py::arg("volume"),
          ("The " + pl +
           " inside a volume (meshpipe.Box, meshpipe.Sphere or a BBox; closed): a vertex if its\n"
           "position is inside, any other element if all its vertices are.")
              .c_str());
    for (ElementKind to : kinds) {
      if (to == k) continue;
      const std::string name = lo + "_to_" + kind_lower(to) + "_selection";
      const char* arg = k == ElementKind::Vertex     ? "min_verts"
                        : k == ElementKind::Halfedge ? "min_he"
                        : k == ElementKind::Edge     ? "min_edges"
                                                     : "min_faces";
      c.def(
          name.c_str(),
          [k, to](py::object self, PySelection& sel, unsigned min) {
            ours(self, sel, "convert");
            if (sel.sel.kind() != k)
              throw py::value_error(std::string("expected a ") + element_kind_name(k) +
                                    "Selection, got a " + element_kind_name(sel.sel.kind()) +
                                    "Selection");
            PyProgress progress("convert", is_chunked(self));
            ProgressFn p = progress.fn();
            return make_selection(self, "convert", true, [&](ChunkedMesh& m) {
              return convert_selection(m, sel.sel, to, min, p);
            });
          },
          py::arg("sel"), py::arg(arg) = 1,
          ("Convert a " + std::string(element_kind_name(k)) + "Selection to a " +
           element_kind_name(to) + "Selection: an element is selected when at least " + arg +
           " of its " + plural[int(k)] +
           " are (for the vertices of other elements: every vertex of a selected one).")
              .c_str());
    }
  }
  c.def(
      "delete",
      [](py::object self, PySelection& sel) {
        ours(self, sel, "delete");
        if (!is_chunked(self)) check_no_views(self.cast<const HalfedgeMesh&>(), "delete");
        PyProgress progress("delete", is_chunked(self));
        DeleteOptions o;
        o.progress = progress.fn();
        DeleteResult r = with_mesh(self, "delete", Use::Write, true,
                                   [&](ChunkedMesh& m) { return delete_selected(m, sel.sel, o); });
        py::dict d;
        d["vertices_before"] = r.vertices_before;
        d["faces_before"] = r.faces_before;
        d["edges_before"] = r.edges_before;
        d["vertices"] = r.vertices;
        d["faces"] = r.faces;
        d["edges"] = r.edges;
        d["boundary_edges"] = r.boundary_edges;
        d["chunks_changed"] = r.chunks_changed;
        return d;
      },
      py::arg("selection"),
      "Delete the selected elements (vertices: with their faces; edges and halfedges: their\n"
      "faces; faces), and the edges and vertices left without faces, then garbage-collect:\n"
      "handles and selections made before are invalid afterwards. A store keeps the change\n"
      "until commit(). Returns counts before and after.");
  c.def(
      "connected_components",
      [](py::object self, std::string vertex_property, std::string face_property) {
        PyProgress progress("components", is_chunked(self));
        ComponentsOptions o;
        o.vertex_property = vertex_property;
        o.face_property = face_property;
        o.progress = progress.fn();
        ComponentsResult r =
            with_mesh(self, "connected_components",
                      vertex_property.empty() && face_property.empty() ? Use::Read : Use::Write,
                      true, [&](ChunkedMesh& m) { return connected_components(m, o); });
        py::dict d;
        d["n_components"] = r.n_components;
        d["n_faces"] = r.n_faces;
        d["n_vertices"] = r.n_vertices;
        return d;
      },
      py::arg("vertex_property") = "", py::arg("face_property") = "",
      "Label the connected components across chunks. Returns {'n_components': n, 'n_faces':\n"
      "[per component], 'n_vertices': [...]}, components ordered by their smallest vertex id\n"
      "(input order for a mesh read from a file). Give vertex_property / face_property names\n"
      "to store each element's label as an int property.");
  c.def(
      "select_small_components",
      [](py::object self, uint64_t min_faces, uint64_t min_vertices) {
        PyProgress progress("components", is_chunked(self));
        ProgressFn p = progress.fn();
        return make_selection(self, "select_small_components", true, [&](ChunkedMesh& m) {
          return select_small_components(m, min_faces, min_vertices, p);
        });
      },
      py::arg("min_faces") = 0, py::arg("min_vertices") = 0,
      "The vertices of every component with fewer than min_faces faces or fewer than\n"
      "min_vertices vertices (0 turns a test off): mesh.delete() of it removes them.");
  c.def(
      "load_selection",
      [](py::object self, const std::string& name) {
        Selection s(ElementKind::Vertex, std::vector<uint64_t>{});
        bool from_store = false;
        if (is_chunked(self)) {
          auto& m = *self.cast<PyChunked&>().mesh;
          for (auto& n : m.saved_selections())
            if (n == name) from_store = true;
          if (from_store) s = m.load_selection(name);
        }
        if (!from_store) {
          FILE* f = std::fopen(name.c_str(), "rb");
          if (!f)
            throw IoError(name + ": no saved selection of that name" +
                          std::string(is_chunked(self) ? " in the store, and no such file" : "") +
                          ": " + std::strerror(errno));
          std::vector<uint8_t> bytes;
          uint8_t buf[1 << 16];
          size_t n;
          while ((n = std::fread(buf, 1, sizeof buf, f)) > 0)
            bytes.insert(bytes.end(), buf, buf + n);
          std::fclose(f);
          s = selection_from_bytes(bytes, name);
        }
        return make_selection(self, "load_selection", false, [&](ChunkedMesh& m) {
          auto ix = m.seam_index();
          check_selection(*ix, s, "load_selection");
          sync_copies(*ix, s, CopyRule::Owner);
          return s;
        });
      },
      py::arg("name"),
      "A saved selection: by name from a store (ChunkedMesh), or from a file written by\n"
      "Selection.save(path). ValueError if it was saved for another mesh or before the mesh\n"
      "changed.");
  c.def(
      "n_selected",
      [](py::object self, PySelection& sel) {
        return count_selected(*sel.index, ours(self, sel, "n_selected").sel);
      },
      py::arg("selection"), "selection.n_selected().");
}

// ------------------------------------------------------------------ ChunkedMesh

/// Iterator over canonical vertices or faces, chunk by chunk.
struct ChunkIter {
  std::shared_ptr<ChunkedMesh> mesh;
  ElementKind kind = ElementKind::Vertex;
  uint32_t chunk = 0;
  std::vector<uint32_t> items;
  size_t pos = 0;
  uint64_t epoch = 0;  // the mesh's when the iterator was made
  bool next(Handle& out) {
    if (mesh->epoch() != epoch)
      throw py::value_error(
          "the mesh changed (delete, simplify...) since this iterator was made: iterate again");
    while (pos >= items.size()) {
      if (chunk >= mesh->n_chunks()) return false;
      items.clear();
      pos = 0;
      py::gil_scoped_release release;  // the pin may wait for room (see the accessors)
      auto p = mesh->pin(chunk);
      if (kind == ElementKind::Vertex) {
        for (Vertex v : p->mesh.vertices())
          if (p->owns(v)) items.push_back(v.idx());
      } else {
        for (Face f : p->mesh.faces()) items.push_back(f.idx());
      }
      ++chunk;
    }
    out = Handle(chunk - 1, items[pos++]);
    return true;
  }
};

ChunkIter make_iter(std::shared_ptr<ChunkedMesh> mesh, ElementKind kind) {
  ChunkIter it;
  it.mesh = std::move(mesh);
  it.kind = kind;
  it.epoch = it.mesh->epoch();
  return it;
}

void bind_chunked_class(py::module_& m) {
  py::class_<ChunkIter>(m, "_ChunkIterator")
      .def("__iter__", [](py::object self) { return self; })
      .def("__next__", [](ChunkIter& it) {
        Handle h;
        if (!it.next(h)) throw py::stop_iteration();
        return typed_handle(h, it.kind);
      });

  py::class_<PyChunked> c(
      m, "ChunkedMesh",
      "A mesh stored as chunks (a .mps store made by `meshpipe import`), paged through a\n"
      "cache under a memory budget. It answers the selection API exactly as an in-memory\n"
      "Mesh does (same results), traversal across chunk seams, counts, commit() and export().\n"
      "Handles carry their chunk: Vertex(3:12) is vertex 12 of chunk 3.");
  c.def_static(
      "open",
      [](const std::string& path, std::string memory) {
        PyChunked p;
        const uint64_t budget = memory.empty() ? 0 : parse_memory_size(memory);
        p.mesh = std::make_shared<ChunkedMesh>(ChunkedMesh::open(path, budget));
        p.path = path;
        return p;
      },
      py::arg("path"), py::arg("memory") = "",
      "Open a store; memory is the cache budget (\"1G\", \"512M\"; default: MESHPIPE_MEMORY_BUDGET "
      "or\n"
      "half the available RAM).");
  c.def_property_readonly(
      "path", [](const PyChunked& p) { return p.path; }, "The store directory.");
  c.def(
      "n_vertices", [](const PyChunked& p) { return p.mesh->n_vertices(); },
      "Distinct vertices (each seam vertex once).");
  c.def(
      "n_faces", [](const PyChunked& p) { return p.mesh->n_faces(); }, "Faces.");
  c.def(
      "n_edges", [](const PyChunked& p) { return p.mesh->n_edges(); }, "Distinct edges.");
  c.def(
      "n_halfedges", [](const PyChunked& p) { return 2 * p.mesh->n_edges(); },
      "Distinct halfedges (2 per edge).");
  c.def(
      "n_boundary_edges", [](const PyChunked& p) { return p.mesh->n_boundary_edges(); },
      "True boundary edges (chunk seams are not boundary).");
  c.def(
      "n_chunks", [](const PyChunked& p) { return p.mesh->n_chunks(); }, "Number of chunks.");
  c.def(
      "vertices",
      [](const PyChunked& p, py::object of) -> py::object {
        if (of.is_none()) return py::cast(make_iter(p.mesh, ElementKind::Vertex));
        if (py::isinstance<Face>(of)) {
          py::list l;
          for (Vertex v : p.mesh->vertices(of.cast<Face>())) l.append(v);
          return py::iter(l);
        }
        py::list l;
        for (Vertex v : p.mesh->vertices(of.cast<Vertex>())) l.append(v);
        return py::iter(l);
      },
      py::arg("of") = py::none(),
      "vertices(): every vertex once (canonical handles), chunk by chunk; vertices(face): its\n"
      "vertices in order; vertices(vertex): its neighbours across seams.");
  c.def(
      "faces",
      [](const PyChunked& p, py::object of) -> py::object {
        if (of.is_none()) return py::cast(make_iter(p.mesh, ElementKind::Face));
        py::list l;
        for (Face f : p.mesh->faces(of.cast<Vertex>())) l.append(f);
        return py::iter(l);
      },
      py::arg("of") = py::none(), "faces(): every face; faces(vertex): the faces around it.");
  // The accessors release the GIL: one called from a select_*_where predicate may wait for
  // room in the cache while another worker, holding a pin, waits for the GIL.
  const auto nogil = py::call_guard<py::gil_scoped_release>();
  c.def(
      "position", [](const PyChunked& p, Vertex v) { return p.mesh->position(v); },
      py::arg("vertex"), nogil, "Position of a vertex.");
  c.def(
      "global_id", [](const PyChunked& p, Vertex v) { return p.mesh->global_id(v); },
      py::arg("vertex"), nogil,
      "The vertex's global id, shared by its seam copies: its index in the imported file, or\n"
      "for a vertex the import split off a non-manifold one (or one added later) 2**63 +\n"
      "chunk * 2**32 + its index in the chunk.");
  c.def(
      "next_halfedge", [](const PyChunked& p, Halfedge h) { return p.mesh->next_halfedge(h); },
      py::arg("halfedge"), nogil,
      "Next halfedge in the face (or along the boundary, across seams).");
  c.def(
      "prev_halfedge", [](const PyChunked& p, Halfedge h) { return p.mesh->prev_halfedge(h); },
      py::arg("halfedge"), nogil, "Previous halfedge.");
  c.def(
      "opposite_halfedge",
      [](const PyChunked& p, Halfedge h) { return p.mesh->opposite_halfedge(h); },
      py::arg("halfedge"), nogil, "The opposite halfedge, in the neighbour chunk across a seam.");
  c.def(
      "from_vertex", [](const PyChunked& p, Halfedge h) { return p.mesh->from_vertex(h); },
      py::arg("halfedge"), nogil, "Vertex at the halfedge's origin (canonical handle).");
  c.def(
      "to_vertex", [](const PyChunked& p, Halfedge h) { return p.mesh->to_vertex(h); },
      py::arg("halfedge"), nogil, "Vertex the halfedge points to.");
  c.def(
      "face", [](const PyChunked& p, Halfedge h) { return p.mesh->face(h); }, py::arg("halfedge"),
      nogil, "Face of a halfedge (invalid on the boundary).");
  c.def(
      "edge",
      [](const PyChunked& p, Halfedge h) {
        p.mesh->pin_element(h, ElementKind::Halfedge);
        return Edge(h.chunk(), h.idx() >> 1);
      },
      py::arg("halfedge"), nogil, "Edge of a halfedge.");
  c.def(
      "halfedge",
      [](const PyChunked& p, py::object x, unsigned i) -> py::object {
        if (py::isinstance<Face>(x)) {
          const Face f = x.cast<Face>();
          py::gil_scoped_release r;
          const Halfedge h = p.mesh->halfedge(f);
          py::gil_scoped_acquire a;
          return py::cast(h);
        }
        if (py::isinstance<Edge>(x)) {
          if (i > 1) throw py::index_error("halfedge(edge, i): i must be 0 or 1");
          const Edge e = x.cast<Edge>();
          {
            py::gil_scoped_release r;
            p.mesh->pin_element(e, ElementKind::Edge);
          }
          return py::cast(Halfedge(e.chunk(), (e.idx() << 1) | i));
        }
        if (!py::isinstance<Vertex>(x))
          throw py::type_error("halfedge: a Face, Edge or Vertex is expected, not " +
                               std::string(py::str(py::type::of(x).attr("__name__"))));
        const Vertex v = x.cast<Vertex>();
        Halfedge h;
        {
          py::gil_scoped_release r;
          h = p.mesh->halfedge(v);
        }
        return py::cast(h);
      },
      py::arg("element"), py::arg("i") = 0,
      "halfedge(face): one of its halfedges; halfedge(vertex): an outgoing one (the invalid\n"
      "handle for a vertex no face uses); halfedge(edge, i): its halfedge i (0 or 1).");
  c.def(
      "is_boundary",
      [](const PyChunked& p, py::object x) {
        if (py::isinstance<Vertex>(x)) {
          const Vertex v = x.cast<Vertex>();
          py::gil_scoped_release r;
          return p.mesh->is_boundary(v);
        }
        if (py::isinstance<Halfedge>(x)) {
          const Halfedge h = x.cast<Halfedge>();
          py::gil_scoped_release r;
          return p.mesh->is_boundary(h);
        }
        if (py::isinstance<Face>(x)) {
          const Face f = x.cast<Face>();
          py::gil_scoped_release r;
          return p.mesh->is_boundary(f);
        }
        throw py::type_error("is_boundary: a Vertex, Halfedge or Face is expected");
      },
      py::arg("element"), "True mesh boundary (never a chunk seam).");
  c.def(
      "commit",
      [](PyChunked& p) {
        MeshUse use(p.mesh.get(), "commit", Use::Write);
        py::gil_scoped_release r;
        p.mesh->commit();
      },
      "Write the changed chunks and publish them as a new generation of the store (atomic).");
  c.def(
      "lod_levels",
      [](const PyChunked& p) {
        py::list out;
        const Manifest* man = p.mesh->manifest();
        if (!man) return out;
        for (const LodLevel& l : man->lod) {
          py::dict d;
          d["faces"] = l.faces;
          d["vertices"] = l.vertices;
          d["error"] = l.error;
          d["chunks"] = l.chunks.size();
          d["parent"] = l.parent;
          d["chunk_error"] = l.chunk_error;
          out.append(d);
        }
        return out;
      },
      "The levels of detail a simplify(..., keep_levels=True) kept, finest first: per level a\n"
      "dict of faces, vertices, error (the largest collapse error so far), chunks (their\n"
      "number), chunk_error (per chunk: the largest collapse error that made it, at least\n"
      "its children's) and parent (per chunk, its chunk at the next level; empty on the\n"
      "last). Any\n"
      "cut through the levels (a chunk, or all its children one level finer) is crack-free.\n"
      "An in-memory mesh has none.");
  c.def(
      "lod_chunk",
      [](const PyChunked& p, uint32_t level, uint32_t index) {
        Chunk ch;
        {
          py::gil_scoped_release r;
          ch = p.mesh->read_lod_chunk(level, index);
        }
        return py::cast(std::move(ch.mesh));
      },
      py::arg("level"), py::arg("index"),
      "Chunk `index` of level `level` (see lod_levels()) as a Mesh, read from its file.");
  c.def(
      "export",
      [](PyChunked& p, const std::string& out) {
        ExportOptions o;
        o.memory_budget = p.mesh->cache() ? p.mesh->cache()->budget() : 0;
        MeshUse use(p.mesh.get(), "export", Use::Read);
        py::gil_scoped_release r;
        export_store(p.path, out, o);
      },
      py::arg("path"),
      "Write the last committed generation to a PLY/OBJ/STL file, seam copies welded.");
  c.def(
      "info", [](PyChunked& p) { return to_text(store_info(p.path)); },
      "The `meshpipe info` report of the last committed generation.");
  c.def("__repr__", [](const PyChunked& p) {
    return "ChunkedMesh('" + p.path + "', " + std::to_string(p.mesh->n_vertices()) + " vertices, " +
           std::to_string(p.mesh->n_faces()) + " faces, " + std::to_string(p.mesh->n_chunks()) +
           " chunks)";
  });
  c.def(
      "save_selection",
      [](py::object self, PySelection& sel, const std::string& name) {
        PyChunked& p = self.cast<PyChunked&>();
        ours(self, sel, "save_selection");
        check_selection(*p.mesh->seam_index(), sel.sel, "save_selection");
        p.mesh->save_selection(name, sel.sel);
      },
      py::arg("selection"), py::arg("name"),
      "Keep a selection in the store under `name` (replacing one of that name); commit()\n"
      "publishes it, load_selection(name) reads it back, also after reopening the store.");
  c.def(
      "saved_selections", [](const PyChunked& p) { return p.mesh->saved_selections(); },
      "Names of the selections saved in the store.");
  c.def(
      "remove_selection",
      [](PyChunked& p, const std::string& name) { return p.mesh->remove_saved_selection(name); },
      py::arg("name"), "Forget a saved selection (at the next commit); False if there was none.");
  add_selection_api(c);
  bind_chunked_properties(m, c);
}

py::dict simplify_result(const SimplifyResult& r) {
  py::dict d;
  d["faces_before"] = r.faces_before;
  d["faces_after"] = r.faces_after;
  d["target_faces"] = r.target_faces;
  d["target_vertices"] = r.target_vertices;
  d["target_met"] = r.target_met();
  d["vertices_before"] = r.vertices_before;
  d["vertices_after"] = r.vertices_after;
  d["unreferenced_removed"] = r.unreferenced_removed;
  d["collapses"] = r.collapses;
  d["max_error"] = r.max_error;
  d["seconds"] = r.seconds;
  py::list passes;
  for (auto& p : r.passes) {
    py::dict x;
    x["chunks"] = p.chunks;
    x["faces_before"] = p.faces_before;
    x["faces_after"] = p.faces_after;
    x["error_limit"] = p.error_limit;
    x["seconds"] = p.seconds;
    passes.append(x);
  }
  d["passes"] = passes;
  return d;
}

py::dict distance_stats(const DistanceStats& d) {
  py::dict x;
  x["samples"] = d.samples;
  x["edge_samples"] = d.edge_samples;
  x["max"] = d.max;
  x["mean"] = d.mean;
  x["rms"] = d.rms;
  x["max_at"] = py::make_tuple(d.max_at.x(), d.max_at.y(), d.max_at.z());
  return x;
}

void bind_compare(py::module_& m) {
  m.def(
      "compare",
      [](py::object a, py::object b, uint64_t samples, uint64_t seed, bool sample_edges,
         bool refine_max, const std::string& memory) {
        CompareOptions o;
        o.samples = samples;
        o.seed = seed;
        o.sample_edges = sample_edges;
        o.refine_max = refine_max;
        o.memory_budget = memory.empty() ? 0 : parse_memory_size(memory);
        PyProgress progress("compare", is_chunked(a) || is_chunked(b));
        o.progress = progress.fn();
        for (const py::object& x : {a, b})
          if (!is_chunked(x) && !py::isinstance<HalfedgeMesh>(x))
            throw py::type_error("compare: a and b must be Mesh or ChunkedMesh, not " +
                                 std::string(py::str(py::type::of(x).attr("__name__"))));
        // a Mesh is lent as a store of one chunk (no copy; lent once if it is both)
        const CompareResult r = with_mesh(a, "compare", Use::Read, false, [&](ChunkedMesh& ca) {
          if (a.is(b)) {
            py::gil_scoped_release release;
            return compare_meshes(ca, ca, o);
          }
          return with_mesh(b, "compare", Use::Read, true,
                           [&](ChunkedMesh& cb) { return compare_meshes(ca, cb, o); });
        });
        py::dict d;
        d["a_to_b"] = distance_stats(r.a_to_b);
        d["b_to_a"] = distance_stats(r.b_to_a);
        d["symmetric"] = distance_stats(r.symmetric);
        d["diagonal"] = r.diagonal;
        d["seconds"] = r.seconds;
        d["text"] = to_text(r);
        return d;
      },
      py::arg("a"), py::arg("b"), py::arg("samples") = 0, py::arg("seed") = 1,
      py::arg("sample_edges") = true, py::arg("refine_max") = true, py::arg("memory") = "",
      "compare(a, b, samples=0, seed=1, sample_edges=True, refine_max=True, memory='')\n"
      "Metro-style surface distance between two meshes (Mesh or ChunkedMesh, any mix), as\n"
      "`meshpipe compare`: `samples` area samples a surface (0 = 10 a face of the larger, at\n"
      "most 20 million) plus every vertex; sample_edges adds samples along the edges and\n"
      "refine_max a climb from the largest distances to their peaks (both for the max only).\n"
      "memory: bytes for the other surface's query structures ('1G'; '' = 1 GiB).\n"
      "Returns {'a_to_b', 'b_to_a', 'symmetric': {samples, edge_samples, max, mean, rms, max_at},\n"
      "'diagonal': of both bounding boxes (the relative unit), 'seconds', 'text': the report}.");
}

/// The options simplify() and simplify_file() share.
SimplifyOptions target_options(uint64_t n_vertices, uint64_t n_faces, double ratio,
                               double max_error, bool lock_boundary, unsigned fit_iterations,
                               const std::string& cost, bool keep_levels, bool keep_unreferenced) {
  SimplifyOptions o;
  o.n_vertices = n_vertices;
  o.n_faces = n_faces;
  o.ratio = ratio;
  o.max_error = max_error;
  o.lock_boundary = lock_boundary;
  o.fit_iterations = fit_iterations;
  o.cost = parse_simplify_cost(cost);
  o.keep_levels = keep_levels;
  o.keep_unreferenced = keep_unreferenced;
  return o;
}

void bind_simplification(py::module_& m) {
  struct MeshSimplification {};
  py::class_<MeshSimplification> c(
      m, "MeshSimplification",
      "Edge collapse simplification (volume or quadric cost) with the quality guards\n"
      "of the paper's Listing 9; on a ChunkedMesh chunk by chunk in parallel, seams locked,\n"
      "the error budget shared by all chunks.");
  c.def_static(
      "simplify",
      [](py::object mesh, py::object selection, uint64_t n_vertices, double aspect_ratio,
         double edge_length, unsigned max_valence, double normal_deviation, double hausdorff_error,
         uint64_t n_faces, double ratio, double max_error, bool lock_boundary,
         unsigned fit_iterations, const std::string& cost, bool keep_levels, bool keep_unreferenced,
         double attribute_weight, std::vector<std::string> attributes) {
        SimplifyOptions o = target_options(n_vertices, n_faces, ratio, max_error, lock_boundary,
                                           fit_iterations, cost, keep_levels, keep_unreferenced);
        o.attribute_weight = attribute_weight;
        o.attributes = std::move(attributes);
        o.aspect_ratio = aspect_ratio;
        o.edge_length = edge_length;
        o.max_valence = max_valence;
        o.normal_deviation = normal_deviation;
        o.hausdorff_error = hausdorff_error;
        if (!is_chunked(mesh) && !py::isinstance<HalfedgeMesh>(mesh))
          throw py::type_error("simplify: a Mesh or ChunkedMesh is expected, not " +
                               std::string(py::str(py::type::of(mesh).attr("__name__"))));
        const PySelection* sel = nullptr;
        if (!selection.is_none()) {
          if (!py::isinstance<PySelection>(selection))
            throw py::type_error("simplify: selection must be a VertexSelection or None");
          sel = &ours(mesh, selection.cast<PySelection&>(), "simplify");
          if (sel->sel.kind() != ElementKind::Vertex)
            throw py::value_error(
                "simplify: the selection must be a VertexSelection (the "
                "vertices that may move or go)");
        }
        PyProgress progress("simplify", is_chunked(mesh));
        o.progress = progress.fn();
        SimplifyResult r;
        if (is_chunked(mesh)) {
          auto cm = mesh.cast<PyChunked&>().mesh;
          MeshUse use(cm.get(), "simplify", Use::Write);
          py::gil_scoped_release release;
          r = simplify(*cm, sel ? &sel->sel : nullptr, o);
        } else {
          HalfedgeMesh& hm = mesh.cast<HalfedgeMesh&>();
          check_no_views(hm, "simplify");
          MeshUse use(&hm, "simplify", Use::Write);
          std::vector<uint8_t> mask;
          if (sel) mask = sel->sel.bits().to_mask(0);
          py::gil_scoped_release release;
          r = simplify(hm, sel ? &mask : nullptr, o);
        }
        return simplify_result(r);
      },
      py::arg("mesh"), py::arg("selection") = py::none(), py::arg("n_vertices") = 0,
      py::arg("aspect_ratio") = 0.0, py::arg("edge_length") = 0.0, py::arg("max_valence") = 0,
      py::arg("normal_deviation") = 0.0, py::arg("hausdorff_error") = 0.0, py::arg("n_faces") = 0,
      py::arg("ratio") = 0.0, py::arg("max_error") = 0.0, py::arg("lock_boundary") = false,
      py::arg("fit_iterations") = 2, py::arg("cost") = "volume", py::arg("keep_levels") = false,
      py::arg("keep_unreferenced") = false, py::arg("attribute_weight") = 0.0,
      py::arg("attributes") = std::vector<std::string>{},
      "simplify(mesh, selection=None, n_vertices=0, aspect_ratio=0, edge_length=0,\n"
      "         max_valence=0, normal_deviation=0, hausdorff_error=0, n_faces=0, ratio=0,\n"
      "         max_error=0, lock_boundary=False, fit_iterations=2, cost='volume',\n"
      "         keep_levels=False, keep_unreferenced=False, attribute_weight=0,\n"
      "         attributes=[])\n"
      "Simplify in place (a Mesh or a ChunkedMesh; commit() a store to keep it). Only the\n"
      "vertices of `selection` may move or go (None: all). Target: n_faces, n_vertices or\n"
      "ratio (default half the faces); max_error stops earlier. Faces count as they are (a\n"
      "polygon once; the result is triangles, never more faces than the input). Vertices no\n"
      "face uses (stray points) are removed (counted in unreferenced_removed) unless\n"
      "keep_unreferenced, when n_vertices counts them too. Every property survives: vertex and\n"
      "face values of the survivors, corner (halfedge) values such as texture coordinates with\n"
      "their seams (a vertex on a UV seam is locked), edge values of the edges kept. Guards (0 = "
      "off): aspect ratio\n"
      "(1 = equilateral), longest new edge, vertex valence, normal deviation in degrees,\n"
      "Hausdorff distance to the original vertices. fit_iterations: rounds of moving the free\n"
      "vertices to fit the input surface at the end (0 = off; not with the guards).\n"
      "cost: 'volume' (Lindstrom-Turk's memoryless volume cost with a share of the input's\n"
      "quadrics: the lowest mean error) or 'quadric' (Garland-Heckbert alone: faster).\n"
      "attribute_weight > 0 weighs attributes in the cost (as meshoptimizer's\n"
      "simplifyWithAttributes): a collapse whose vertices' values differ by d costs as much\n"
      "more as a distance of attribute_weight * d (in units of the mesh's size) would; the\n"
      "float and vector vertex and corner properties named in `attributes` (all if empty).\n"
      "keep_levels (stores): keep the input and every pass as levels of detail in the store\n"
      "(ChunkedMesh.lod_levels(), lod_chunk()).\n"
      "Returns faces/vertices before and after, target_faces / target_vertices and\n"
      "target_met, unreferenced_removed, the largest collapse error, time and per-pass\n"
      "figures.");
  c.def_static(
      "simplify_file",
      [](const std::string& input, const std::string& output, uint64_t n_vertices, uint64_t n_faces,
         double ratio, double max_error, bool lock_boundary, unsigned fit_iterations,
         const std::string& cost, bool keep_levels, bool keep_unreferenced,
         const std::string& memory, const std::string& tmp) {
        SimplifyFileOptions so;
        so.simplify = target_options(n_vertices, n_faces, ratio, max_error, lock_boundary,
                                     fit_iterations, cost, keep_levels, keep_unreferenced);
        SimplifyOptions& o = so.simplify;
        so.memory_budget = memory.empty() ? 0 : parse_memory_size(memory);
        so.tmp_dir = tmp;
        PyProgress progress("simplify", true);
        o.progress = progress.fn();
        SimplifyFileResult r;
        {
          py::gil_scoped_release release;
          r = simplify_file(input, output, so);
        }
        py::dict d = simplify_result(r.simplify);
        d["out_of_core"] = r.out_of_core;
        d["estimated_faces"] = r.estimated_faces;
        return d;
      },
      py::arg("input"), py::arg("output"), py::arg("n_vertices") = 0, py::arg("n_faces") = 0,
      py::arg("ratio") = 0.0, py::arg("max_error") = 0.0, py::arg("lock_boundary") = false,
      py::arg("fit_iterations") = 2, py::arg("cost") = "volume", py::arg("keep_levels") = false,
      py::arg("keep_unreferenced") = false, py::arg("memory") = "", py::arg("tmp") = "",
      "simplify_file(input, output, n_vertices=0, n_faces=0, ratio=0, max_error=0,\n"
      "              lock_boundary=False, fit_iterations=2, cost='volume', keep_levels=False,\n"
      "              keep_unreferenced=False, memory='', tmp='')\n"
      "`meshpipe simplify` from Python: two stores (a new output store, copied from the input\n"
      "and simplified there), or two files (in memory when the file fits `memory`, else out of\n"
      "core through a temporary store in `tmp`, default beside the output). `memory` is the\n"
      "peak of the whole run ('1G'; '' = MESHPIPE_MEMORY_BUDGET or half the available RAM).\n"
      "The output appears only when complete. Returns simplify()'s dict and out_of_core.");
}

}  // namespace

void bind_chunked(py::module_& m, MeshClass& mesh) {
  py::class_<Volume> v(m, "Volume", "A region of space for select_*_inside: Box or Sphere.");
  v.def("contains", &Volume::contains, py::arg("point"), "True if the point is inside.");
  m.def(
      "Box",
      [](const Vec3& lo, const Vec3& hi) {
        BBox b;
        b.min = lo;
        b.max = hi;
        return Volume::make_box(b);
      },
      py::arg("min"), py::arg("max"), "An axis-aligned box volume (closed).");
  m.def(
      "Sphere", [](const Vec3& c, double r) { return Volume::make_sphere(c, r); },
      py::arg("center"), py::arg("radius"), "A ball volume (closed).");
  m.def(
      "import_mesh",
      [](const std::string& input, const std::string& store, std::string memory,
         uint32_t chunk_faces, std::string tmp, bool lenient) {
        ImportOptions o;
        o.memory_budget = memory.empty() ? 0 : parse_memory_size(memory);
        o.chunk_faces = chunk_faces;
        o.tmp_dir = tmp;
        o.read.lenient = lenient;
        PyProgress progress("import", true);
        o.progress = progress.fn();
        ImportReport r;
        {
          py::gil_scoped_release release;
          r = import_mesh(input, store, o);
        }
        py::dict d;
        d["vertices"] = r.vertices;
        d["faces"] = r.faces;
        d["edges"] = r.edges;
        d["boundary_edges"] = r.boundary_edges;
        d["chunks"] = r.chunks;
        d["seam_vertices"] = r.seam_vertices;
        d["seconds"] = r.seconds;
        d["peak_rss_bytes"] = r.peak_rss_bytes;
        return d;
      },
      py::arg("input"), py::arg("store"), py::arg("memory") = "", py::arg("chunk_faces") = 131072,
      py::arg("tmp") = "", py::arg("lenient") = false,
      "Import a PLY/OBJ/STL file of any size into a new store (as `meshpipe import`), within\n"
      "the memory budget (\"1G\"; default MESHPIPE_MEMORY_BUDGET or half the available RAM).\n"
      "Returns the counts. Ctrl-C cancels and removes the unfinished store.");
  bind_selection(m);
  bind_chunked_class(m);
  bind_simplification(m);
  bind_compare(m);
  add_selection_api(mesh);
  mesh.def(
      "commit", [](HalfedgeMesh&) {},
      "Nothing to publish for an in-memory mesh (save() writes a file); here so that a script\n"
      "runs unchanged on a Mesh and on a ChunkedMesh.");
  mesh.def(
      "n_chunks", [](const HalfedgeMesh&) { return 1; }, "1: an in-memory mesh is one chunk.");
}

}  // namespace meshpipe::python
