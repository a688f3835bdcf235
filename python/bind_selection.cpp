// The Selection classes and the selection API that Mesh and ChunkedMesh share: builders
// (select_*_where, by_expr, inside, boundary), conversions, topology operators, components
// and deletion, with the same results on both (an in-memory Mesh is lent to the chunked
// operations without a copy: ChunkedMesh::Borrowed).
#include <pybind11/functional.h>
#include <pybind11/numpy.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

#include "bind_shared.h"
#include "ops/components.h"
#include "ops/delete_elements.h"
#include "ops/select.h"
#include "ops/select_convert.h"

namespace meshpipe::python {

namespace {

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

void bind_selection_classes(py::module_& m) {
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

}  // namespace

void bind_selection(py::module_& m) {
  bind_selection_classes(m);
}
void add_mesh_selection_api(MeshClass& c) {
  add_selection_api(c);
}
void add_chunked_selection_api(py::class_<PyChunked>& c) {
  add_selection_api(c);
}

}  // namespace meshpipe::python
