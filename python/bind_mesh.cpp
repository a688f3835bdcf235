// The Mesh class (HalfedgeMesh): construction, counts, traversal, circulators, geometry,
// numpy views, deletion and validation. Properties and file I/O are added in other files.
//
// Every method taking a handle checks it first: a handle outside the mesh raises IndexError,
// and queries that walk the connectivity of a deleted element raise ValueError, so that no
// Python call can read out of bounds or loop forever.
#include <pybind11/numpy.h>

#include "bind.h"
#include "bind_guard.h"

namespace meshpipe::python {

namespace {

// Python iteration. The mesh can change between two steps of a Python loop: elements may be
// added or deleted (marked) meanwhile, and the iterators re-check every index against the
// mesh's current sizes; once the mesh renumbered its elements (garbage collection, clear), an
// iterator made before raises ValueError. They walk exactly as HalfedgeMesh::Range and
// HalfedgeMesh::Circulator do.

/// Refuses a call that resizes the mesh's arrays while an operation uses the mesh or numpy
/// views of its arrays exist.
void grow_check(const HalfedgeMesh& m, const char* what) {
  check_idle(&m, what, true);
  check_no_views(m, what);
}

/// The mesh's identity and renumbering count when an iterator was made.
struct Made {
  uint64_t uid, renumberings;
  explicit Made(const HalfedgeMesh& m) : uid(m.uid()), renumberings(m.renumberings()) {}
  void check(const HalfedgeMesh& m) const {
    if (m.uid() != uid || m.renumberings() != renumberings)
      throw py::value_error(
          "the mesh was garbage-collected, cleared or replaced since this iterator was made: "
          "iterate again");
  }
};

/// All elements of kind H that are not deleted, in index order.
template <class H>
struct ElementIterator {
  const HalfedgeMesh* m;
  uint32_t i;
  Made made;
  void skip() {
    if (!m->has_garbage()) return;
    const size_t n = KindName<H>::size(*m);
    while (i < n && m->is_deleted(H(m->chunk_id(), i))) ++i;
  }
  H operator*() const { return H(m->chunk_id(), i); }
  ElementIterator& operator++() {
    made.check(*m);
    ++i;
    skip();
    return *this;
  }
};
struct ElementEnd {};
template <class H>
bool operator==(const ElementIterator<H>& it, ElementEnd) {
  it.made.check(*it.m);
  return it.i >= KindName<H>::size(*it.m);
}

/// A one-ring (clockwise outgoing halfedges of a vertex) or a face loop, handing out
/// Get(mesh, halfedge). Stops after halfedges_size() steps at most.
template <bool FaceLoop, class Get>
struct LoopIterator {
  const HalfedgeMesh* m;
  Halfedge start, h;
  size_t steps;
  Made made;
  auto operator*() const { return Get()(*m, h); }
  LoopIterator& operator++() {
    if (h.is_valid() && h.idx() < m->halfedges_size())
      h = FaceLoop ? m->next_halfedge(h) : m->cw_rotated_halfedge(h);
    else
      h = Halfedge();
    ++steps;
    return *this;
  }
};
struct LoopEnd {};
template <bool FaceLoop, class Get>
bool operator==(const LoopIterator<FaceLoop, Get>& it, LoopEnd) {
  it.made.check(*it.m);
  return !it.h.is_valid() || it.h.idx() >= it.m->halfedges_size() ||
         (it.steps > 0 && it.h == it.start) || it.steps > it.m->halfedges_size();
}

struct ToVertex {
  Vertex operator()(const HalfedgeMesh& m, Halfedge h) const { return m.to_vertex(h); }
};
struct Same {
  Halfedge operator()(const HalfedgeMesh&, Halfedge h) const { return h; }
};

/// Python iterator over all live elements of kind H (the caller keeps the mesh alive).
template <class H>
py::iterator iterate_all(const HalfedgeMesh& m) {
  ElementIterator<H> first{&m, 0, Made(m)};
  first.skip();
  return py::make_iterator(first, ElementEnd{});
}

/// Python iterator over a loop starting at `start` (empty if `start` is invalid).
template <bool FaceLoop, class Get>
py::iterator iterate_loop(const HalfedgeMesh& m, Halfedge start) {
  return py::make_iterator(LoopIterator<FaceLoop, Get>{&m, start, start, 0, Made(m)}, LoopEnd{});
}

/// Per-kind methods: is_valid, is_deleted, is_boundary, and the all-elements iterator.
template <class H>
void bind_kind(MeshClass& c) {
  using K = KindName<H>;
  const std::string k = K::lower;
  c.def(
      "is_valid", [](const HalfedgeMesh& m, H h) { return m.is_valid(h); }, py::arg(K::lower),
      ("True if the " + k + " handle indexes an element of this mesh (deleted ones included).")
          .c_str());
  c.def(
      "is_deleted",
      [](const HalfedgeMesh& m, H h) {
        check(m, h);
        return m.is_deleted(h);
      },
      py::arg(K::lower),
      ("True if the " + k + " is marked deleted (until garbage_collection()).").c_str());
  std::string boundary_doc;
  if constexpr (std::is_same_v<H, Vertex>)
    boundary_doc = "True if the vertex is on the mesh boundary (an isolated vertex counts).";
  else if constexpr (std::is_same_v<H, Halfedge>)
    boundary_doc = "True if the halfedge has no face.";
  else if constexpr (std::is_same_v<H, Edge>)
    boundary_doc = "True if one of the edge's halfedges has no face.";
  else
    boundary_doc = "True if one of the face's edges is a boundary edge.";
  c.def(
      "is_boundary",
      [](const HalfedgeMesh& m, H h) {
        if constexpr (std::is_same_v<H, Face>)
          check_live(m, h);
        else
          check(m, h);
        return m.is_boundary(h);
      },
      py::arg(K::lower), boundary_doc.c_str());
  c.def(
      K::plural, [](const HalfedgeMesh& m) { return iterate_all<H>(m); }, py::keep_alive<0, 1>(),
      ("Iterator over all " + std::string(K::plural) +
       " that are not deleted, in index order. Elements may be added or deleted while\n"
       "iterating; after garbage_collection() or clear() the iterator raises ValueError.")
          .c_str());
}

py::array points_view(HalfedgeMesh& m) {
  check_idle(&m, "points", false);
  auto a = m.get_vertex_property<Vec3>("mp:point").array();
  const auto& p = a->vector();
  return export_view(a, py::dtype::of<double>(),
                     {static_cast<py::ssize_t>(p.size()), py::ssize_t(3)},
                     {static_cast<py::ssize_t>(sizeof(Vec3)), py::ssize_t(sizeof(double))},
                     p.empty() ? nullptr : p.data()->data(), true);
}

py::array_t<int64_t> face_indices(const HalfedgeMesh& m) {
  py::array_t<int64_t> out({static_cast<py::ssize_t>(m.n_faces()), py::ssize_t(3)});
  auto a = out.mutable_unchecked<2>();
  py::ssize_t row = 0;
  for (Face f : m.faces()) {
    if (m.valence(f) != 3)
      throw py::value_error(handle_repr(f) + " has " + std::to_string(m.valence(f)) +
                            " sides: face_indices() needs a triangle mesh (use "
                            "polygon_indices())");
    int col = 0;
    for (Vertex v : m.vertices(f)) a(row, col++) = v.idx();
    ++row;
  }
  return out;
}

py::tuple polygon_indices(const HalfedgeMesh& m) {
  std::vector<int64_t> offsets{0}, indices;
  offsets.reserve(m.n_faces() + 1);
  indices.reserve(3 * m.n_faces());
  for (Face f : m.faces()) {
    for (Vertex v : m.vertices(f)) indices.push_back(v.idx());
    offsets.push_back(static_cast<int64_t>(indices.size()));
  }
  auto to_array = [](const std::vector<int64_t>& v) {
    py::array_t<int64_t> a(static_cast<py::ssize_t>(v.size()));
    std::copy(v.begin(), v.end(), a.mutable_data());
    return a;
  };
  return py::make_tuple(to_array(offsets), to_array(indices));
}

/// Mesh.from_arrays(points, faces).
py::object from_arrays(py::object points, py::object faces) {
  using IntArray = py::array_t<int64_t, py::array::c_style | py::array::forcecast>;
  auto pts = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(points);
  if (!pts || pts.ndim() != 2 || pts.shape(1) != 3)
    throw py::value_error("from_arrays: points must be an (n, 3) array of numbers");
  std::vector<uint64_t> offsets{0}, indices;
  auto add_index = [&](int64_t i) {
    if (i < 0 || i >= pts.shape(0))
      throw py::value_error("from_arrays: vertex index " + std::to_string(i) + " out of range (" +
                            std::to_string(pts.shape(0)) + " points)");
    indices.push_back(static_cast<uint64_t>(i));
  };
  if (py::isinstance<py::array>(faces)) {
    IntArray regular = IntArray::ensure(faces);
    if (!regular || regular.ndim() != 2)
      throw py::value_error("from_arrays: a faces array must be an (m, k) integer array");
    auto f = regular.unchecked<2>();
    for (py::ssize_t r = 0; r < f.shape(0); ++r) {
      for (py::ssize_t k = 0; k < f.shape(1); ++k) add_index(f(r, k));
      offsets.push_back(indices.size());
    }
  } else {
    for (py::handle face : faces) {
      for (py::handle i : face) add_index(i.cast<int64_t>());
      offsets.push_back(indices.size());
    }
  }
  HalfedgeMesh mesh;
  BuildReport report;
  {
    py::gil_scoped_release release;
    auto p = pts.unchecked<2>();
    mesh.reserve(static_cast<size_t>(p.shape(0)), indices.size(), offsets.size() - 1);
    for (py::ssize_t i = 0; i < p.shape(0); ++i) mesh.add_vertex(Vec3(p(i, 0), p(i, 1), p(i, 2)));
    report = mesh.build_from_polygons(offsets.data(), indices.data(), offsets.size() - 1);
  }
  py::object out = py::cast(std::move(mesh));
  out.attr("build_report") = build_report_dict(report);
  return out;
}

}  // namespace

py::dict build_report_dict(const BuildReport& r) {
  py::dict d;
  d["input_vertices"] = r.input_vertices;
  d["referenced_vertices"] = r.referenced_vertices;
  d["input_faces"] = r.input_faces;
  py::dict arity;
  arity["triangles"] = r.faces_by_arity[0];
  arity["quads"] = r.faces_by_arity[1];
  arity["polygons"] = r.faces_by_arity[2];
  d["faces_by_arity"] = arity;
  py::dict counts;
  for (auto& [n, count] : r.arity_counts) counts[py::int_(n)] = count;
  d["arity_counts"] = counts;
  d["edges"] = r.edges;
  d["boundary_edges"] = r.boundary_edges;
  d["boundary_loops"] = r.boundary_loops;
  d["components"] = r.components;
  d["nonmanifold_edges"] = r.nonmanifold_edges;
  d["inconsistent_edges"] = r.inconsistent_edges;
  d["nonmanifold_vertices"] = r.nonmanifold_vertices;
  d["degenerate_faces"] = r.degenerate_faces;
  d["split_vertices"] = r.split_vertices;
  d["vertices_added"] = r.vertices_added;
  d["faces_added"] = r.faces_added;
  return d;
}

MeshClass bind_mesh(py::module_& m) {
  MeshClass c(m, "Mesh", py::dynamic_attr(),
              "A polygon mesh with halfedge connectivity and named, typed properties.\n\n"
              "Deletion only marks elements; garbage_collection() removes them and renumbers\n"
              "the survivors (in order), which invalidates handles and numpy views.");
  c.attr("build_report") = py::none();
  c.attr("read_stats") = py::none();

  // ------------------------------------------------------------------ construction
  c.def(py::init<>(), "An empty mesh.");
  c.def(
      "copy", [](const HalfedgeMesh& mesh) { return HalfedgeMesh(mesh); },
      "A deep copy (connectivity, positions and every property).");
  c.def(
      "__copy__", [](const HalfedgeMesh& mesh) { return HalfedgeMesh(mesh); }, "A deep copy.");
  c.def(
      "__deepcopy__", [](const HalfedgeMesh& mesh, py::object) { return HalfedgeMesh(mesh); },
      py::arg("memo"), "A deep copy.");
  c.def_static("from_arrays", &from_arrays, py::arg("points"), py::arg("faces"),
               "Build a mesh from an (n, 3) array of points and faces given as an (m, k) index\n"
               "array or a list of index sequences (polygons of any size). Non-manifold input\n"
               "is repaired as when loading a file (see `build_report` on the result).\n"
               "Raises ValueError on bad shapes or out-of-range indices.");
  c.def(
      "add_vertex",
      [](HalfedgeMesh& mesh, const Vec3& p) {
        grow_check(mesh, "add_vertex");
        return mesh.add_vertex(p);
      },
      py::arg("position"),
      "Add an isolated vertex at `position` (a Vec3 or 3 numbers); returns its handle.");
  auto check_verts = [](const HalfedgeMesh& mesh, std::initializer_list<Vertex> vs) {
    for (Vertex v : vs) check(mesh, v);
  };
  c.def(
      "add_triangle",
      [check_verts](HalfedgeMesh& mesh, Vertex v0, Vertex v1, Vertex v2) {
        check_verts(mesh, {v0, v1, v2});
        grow_check(mesh, "add_triangle");
        return mesh.add_triangle(v0, v1, v2);
      },
      py::arg("v0"), py::arg("v1"), py::arg("v2"),
      "Add the triangle (v0, v1, v2), counter-clockwise. Raises TopologyError (a ValueError)\n"
      "if it would make the mesh non-manifold or repeats a vertex, IndexError on bad handles.");
  c.def(
      "add_quad",
      [check_verts](HalfedgeMesh& mesh, Vertex v0, Vertex v1, Vertex v2, Vertex v3) {
        check_verts(mesh, {v0, v1, v2, v3});
        grow_check(mesh, "add_quad");
        return mesh.add_quad(v0, v1, v2, v3);
      },
      py::arg("v0"), py::arg("v1"), py::arg("v2"), py::arg("v3"),
      "Add the quad (v0, v1, v2, v3), counter-clockwise. Errors as add_triangle().");
  c.def(
      "add_face",
      [](HalfedgeMesh& mesh, const std::vector<Vertex>& vertices) {
        for (Vertex v : vertices) check(mesh, v);
        grow_check(mesh, "add_face");
        return mesh.add_face(vertices);
      },
      py::arg("vertices"),
      "Add a polygon of 3 or more distinct vertices in counter-clockwise order. Raises\n"
      "ValueError for fewer than 3 vertices, TopologyError (a ValueError) on a repeated vertex\n"
      "or a complex vertex/edge, IndexError on bad handles.");
  c.def(
      "reserve",
      [](HalfedgeMesh& mesh, size_t nv, size_t ne, size_t nf) {
        grow_check(mesh, "reserve");
        mesh.reserve(nv, ne, nf);
      },
      py::arg("n_vertices"), py::arg("n_edges"), py::arg("n_faces"),
      "Reserve room for this many elements.");
  c.def(
      "clear",
      [](HalfedgeMesh& mesh) {
        grow_check(mesh, "clear");
        mesh.clear();
      },
      "Remove every element and every property.");

  // ------------------------------------------------------------------ counts
  c.def("n_vertices", &HalfedgeMesh::n_vertices, "Number of vertices that are not deleted.");
  c.def("n_halfedges", &HalfedgeMesh::n_halfedges, "Number of halfedges that are not deleted.");
  c.def("n_edges", &HalfedgeMesh::n_edges, "Number of edges that are not deleted.");
  c.def("n_faces", &HalfedgeMesh::n_faces, "Number of faces that are not deleted.");
  c.def("vertices_size", &HalfedgeMesh::vertices_size,
        "Size of the vertex arrays, deleted vertices included (the valid index range).");
  c.def("halfedges_size", &HalfedgeMesh::halfedges_size,
        "Size of the halfedge arrays, deleted ones included.");
  c.def("edges_size", &HalfedgeMesh::edges_size, "Size of the edge arrays, deleted included.");
  c.def("faces_size", &HalfedgeMesh::faces_size, "Size of the face arrays, deleted included.");
  c.def("is_empty", &HalfedgeMesh::is_empty, "True if the mesh has no vertex.");
  c.def("has_garbage", &HalfedgeMesh::has_garbage,
        "True if elements are marked deleted (garbage_collection() would remove them).");
  c.def("chunk_id", &HalfedgeMesh::chunk_id, "Chunk id carried by the handles (0 in memory).");
  c.def(
      "__repr__",
      [](const HalfedgeMesh& mesh) {
        return "Mesh(n_vertices=" + std::to_string(mesh.n_vertices()) +
               ", n_edges=" + std::to_string(mesh.n_edges()) +
               ", n_faces=" + std::to_string(mesh.n_faces()) + ")";
      },
      "\"Mesh(n_vertices=.., n_edges=.., n_faces=..)\" (deleted elements not counted).");

  bind_kind<Vertex>(c);
  bind_kind<Halfedge>(c);
  bind_kind<Edge>(c);
  bind_kind<Face>(c);

  // ------------------------------------------------------------------ traversal
  // Halfedge -> X queries (Listing 1).
  using HQuery = Halfedge (HalfedgeMesh::*)(Halfedge) const;
  struct HDef {
    const char* name;
    HQuery fn;
    const char* doc;
  };
  const HDef hdefs[] = {
      {"next_halfedge", &HalfedgeMesh::next_halfedge, "The next halfedge in the face loop."},
      {"prev_halfedge", &HalfedgeMesh::prev_halfedge, "The previous halfedge in the face loop."},
      {"opposite_halfedge", &HalfedgeMesh::opposite_halfedge,
       "The other halfedge of the same edge (index h ^ 1)."},
      {"cw_rotated_halfedge", &HalfedgeMesh::cw_rotated_halfedge,
       "The next outgoing halfedge of from_vertex(h), clockwise."},
      {"ccw_rotated_halfedge", &HalfedgeMesh::ccw_rotated_halfedge,
       "The next outgoing halfedge of from_vertex(h), counter-clockwise."},
  };
  for (const HDef& d : hdefs) {
    HQuery fn = d.fn;
    c.def(
        d.name,
        [fn](const HalfedgeMesh& mesh, Halfedge h) {
          check(mesh, h);
          return (mesh.*fn)(h);
        },
        py::arg("halfedge"), d.doc);
  }
  c.def(
      "from_vertex",
      [](const HalfedgeMesh& mesh, Halfedge h) {
        check(mesh, h);
        return mesh.from_vertex(h);
      },
      py::arg("halfedge"), "The vertex the halfedge starts at.");
  c.def(
      "to_vertex",
      [](const HalfedgeMesh& mesh, Halfedge h) {
        check(mesh, h);
        return mesh.to_vertex(h);
      },
      py::arg("halfedge"), "The vertex the halfedge points to.");
  c.def(
      "edge",
      [](const HalfedgeMesh& mesh, Halfedge h) {
        check(mesh, h);
        return mesh.edge(h);
      },
      py::arg("halfedge"), "The edge of the halfedge (index h // 2).");
  c.def(
      "face",
      [](const HalfedgeMesh& mesh, Halfedge h) {
        check(mesh, h);
        return mesh.face(h);
      },
      py::arg("halfedge"), "The face of the halfedge; an invalid Face for a boundary halfedge.");
  c.def(
      "face",
      [](const HalfedgeMesh& mesh, Edge e, unsigned i) {
        check(mesh, e);
        if (i > 1) throw py::index_error("face(edge, i): i must be 0 or 1");
        return mesh.face(e, i);
      },
      py::arg("edge"), py::arg("i"),
      "The face of halfedge i (0 or 1) of the edge (may be invalid).");
  c.def(
      "halfedge",
      [](const HalfedgeMesh& mesh, Vertex v) {
        check(mesh, v);
        return mesh.halfedge(v);
      },
      py::arg("vertex"),
      "One outgoing halfedge of the vertex (a boundary one if the vertex is on the boundary);\n"
      "an invalid Halfedge for an isolated vertex.");
  c.def(
      "halfedge",
      [](const HalfedgeMesh& mesh, Face f) {
        check(mesh, f);
        return mesh.halfedge(f);
      },
      py::arg("face"),
      "One halfedge of the face: the one pointing to its first vertex (vertices(f) starts at\n"
      "its to_vertex).");
  c.def(
      "halfedge",
      [](const HalfedgeMesh& mesh, Edge e, unsigned i) {
        check(mesh, e);
        if (i > 1) throw py::index_error("halfedge(edge, i): i must be 0 or 1");
        return mesh.halfedge(e, i);
      },
      py::arg("edge"), py::arg("i"), "Halfedge i (0 or 1) of the edge, i.e. Halfedge(2e + i).");
  c.def(
      "vertex",
      [](const HalfedgeMesh& mesh, Edge e, unsigned i) {
        check(mesh, e);
        if (i > 1) throw py::index_error("vertex(edge, i): i must be 0 or 1");
        return mesh.vertex(e, i);
      },
      py::arg("edge"), py::arg("i"), "to_vertex(halfedge(e, i)).");
  c.def(
      "find_halfedge",
      [](const HalfedgeMesh& mesh, Vertex a, Vertex b) {
        check_live(mesh, a);
        check(mesh, b);
        return mesh.find_halfedge(a, b);
      },
      py::arg("start"), py::arg("end"),
      "The halfedge from `start` to `end`, or an invalid Halfedge if there is none.");
  c.def(
      "find_edge",
      [](const HalfedgeMesh& mesh, Vertex a, Vertex b) {
        check_live(mesh, a);
        check(mesh, b);
        return mesh.find_edge(a, b);
      },
      py::arg("a"), py::arg("b"), "The edge between a and b, or an invalid Edge.");

  // ------------------------------------------------------------------ circulators
  c.def(
      "vertices",
      [](const HalfedgeMesh& mesh, Vertex v) {
        check_live(mesh, v);
        return iterate_loop<false, ToVertex>(mesh, mesh.halfedge(v));
      },
      py::arg("vertex"), py::keep_alive<0, 1>(),
      "Iterator over the neighbour vertices of a vertex (clockwise). ValueError if deleted.");
  c.def(
      "vertices",
      [](const HalfedgeMesh& mesh, Face f) {
        check_live(mesh, f);
        return iterate_loop<true, ToVertex>(mesh, mesh.halfedge(f));
      },
      py::arg("face"), py::keep_alive<0, 1>(),
      "Iterator over the vertices of a face, in order (as given to add_face).");
  c.def(
      "halfedges",
      [](const HalfedgeMesh& mesh, Vertex v) {
        check_live(mesh, v);
        return iterate_loop<false, Same>(mesh, mesh.halfedge(v));
      },
      py::arg("vertex"), py::keep_alive<0, 1>(),
      "Iterator over the outgoing halfedges of a vertex (clockwise).");
  c.def(
      "halfedges",
      [](const HalfedgeMesh& mesh, Face f) {
        check_live(mesh, f);
        return iterate_loop<true, Same>(mesh, mesh.halfedge(f));
      },
      py::arg("face"), py::keep_alive<0, 1>(),
      "Iterator over the halfedges of a face, in order, starting at halfedge(f).");
  c.def(
      "faces",
      [](const HalfedgeMesh& mesh, Vertex v) {
        check_live(mesh, v);
        return py::iter(py::cast(mesh.faces(v)));
      },
      py::arg("vertex"), "Iterator over the faces around a vertex (boundary gaps skipped).");

  // ------------------------------------------------------------------ topology queries
  c.def(
      "is_isolated",
      [](const HalfedgeMesh& mesh, Vertex v) {
        check(mesh, v);
        return mesh.is_isolated(v);
      },
      py::arg("vertex"), "True if the vertex has no edge.");
  c.def(
      "is_manifold",
      [](const HalfedgeMesh& mesh, Vertex v) {
        check_live(mesh, v);
        return mesh.is_manifold(v);
      },
      py::arg("vertex"), "True if the faces around the vertex form a single fan.");
  c.def(
      "valence",
      [](const HalfedgeMesh& mesh, Vertex v) {
        check_live(mesh, v);
        return mesh.valence(v);
      },
      py::arg("vertex"), "Number of edges at the vertex.");
  c.def(
      "valence",
      [](const HalfedgeMesh& mesh, Face f) {
        check_live(mesh, f);
        return mesh.valence(f);
      },
      py::arg("face"), "Number of sides of the face.");
  c.def("is_triangle_mesh", &HalfedgeMesh::is_triangle_mesh,
        "True if every face that is not deleted is a triangle.");

  // ------------------------------------------------------------------ geometry
  c.def(
      "position",
      [](const HalfedgeMesh& mesh, Vertex v) -> Vec3 {
        check(mesh, v);
        return mesh.position(v);
      },
      py::arg("vertex"), "The position of the vertex (a copy; use set_position to change it).");
  c.def(
      "set_position",
      [](HalfedgeMesh& mesh, Vertex v, const Vec3& p) {
        check(mesh, v);
        check_idle(&mesh, "set_position", true);
        mesh.position(v) = p;
      },
      py::arg("vertex"), py::arg("position"), "Move the vertex to `position`.");
  c.def("points", &points_view,
        "The positions as an (vertices_size(), 3) float64 numpy array that VIEWS the mesh's\n"
        "storage (no copy): row i is vertex i, deleted vertices included; writing to it moves\n"
        "the vertices. While a view (or an array made from it without copying) exists, calls\n"
        "that would resize the mesh's arrays (add_vertex, add_face..., garbage_collection,\n"
        "clear, delete, simplify) raise BufferError, as a bytearray does: `del` the view or\n"
        "keep a copy (mesh.points().copy()).");
  c.def("face_indices", &face_indices,
        "The faces of a triangle mesh as a new (n_faces(), 3) int64 array of vertex indices\n"
        "(rows of points()), deleted faces skipped. ValueError if a face is not a triangle.");
  c.def("polygon_indices", &polygon_indices,
        "The faces as (offsets, indices) int64 arrays: face i has vertex indices\n"
        "indices[offsets[i]:offsets[i + 1]]. Works for any polygon mesh.");
  c.def("bounds", &HalfedgeMesh::bounds,
        "The bounding box of the vertices that are not deleted (a BBox; `lo, hi = ...` works).");

  // ------------------------------------------------------------------ deletion, validation
  c.def(
      "delete_vertex",
      [](HalfedgeMesh& mesh, Vertex v) {
        check(mesh, v);
        check_idle(&mesh, "delete_vertex", true);
        mesh.delete_vertex(v);
      },
      py::arg("vertex"), "Mark the vertex and every face around it deleted.");
  c.def(
      "delete_edge",
      [](HalfedgeMesh& mesh, Edge e) {
        check(mesh, e);
        check_idle(&mesh, "delete_edge", true);
        mesh.delete_edge(e);
      },
      py::arg("edge"), "Mark the faces of the edge (and so the edge) deleted.");
  c.def(
      "delete_face",
      [](HalfedgeMesh& mesh, Face f) {
        check(mesh, f);
        check_idle(&mesh, "delete_face", true);
        mesh.delete_face(f);
      },
      py::arg("face"),
      "Mark the face deleted; edges and vertices left without faces are deleted with it.");
  c.def(
      "garbage_collection",
      [](HalfedgeMesh& mesh) {
        if (!mesh.has_garbage()) return;
        grow_check(mesh, "garbage_collection");
        MeshUse use(&mesh, "garbage_collection", Use::Write);
        py::gil_scoped_release release;
        mesh.garbage_collection();
      },
      "Remove deleted elements for good, compacting every property in step. Survivors keep\n"
      "their relative order but get new indices: old handles and numpy views are invalid.");
  c.def(
      "check_topology",
      [](const HalfedgeMesh& mesh) {
        MeshUse use(&mesh, "check_topology", Use::Read);
        py::gil_scoped_release release;
        return mesh.check_topology().errors;
      },
      "Validate the whole halfedge structure. Returns a list of problems (at most 100), each\n"
      "naming the element; an empty list means the structure is valid.");
  c.def(
      "is_valid_topology",
      [](const HalfedgeMesh& mesh) {
        MeshUse use(&mesh, "is_valid_topology", Use::Read);
        py::gil_scoped_release release;
        return mesh.check_topology().ok();
      },
      "True if check_topology() finds no problem.");
  return c;
}

}  // namespace meshpipe::python
