// ChunkedMesh (a store opened with mp.open): counts, traversal across seams, iterators, commit,
// export, levels of detail, saved selections; volumes and import_mesh. The GIL is released in
// every call that loops over chunks without calling back into Python; on a store, long calls
// show a tqdm progress bar when stderr is a terminal (MESHPIPE_PROGRESS=0 turns it off) and
// Ctrl-C cancels them (KeyboardInterrupt).
#include <pybind11/functional.h>
#include <pybind11/numpy.h>

#include <pybind11/stl/filesystem.h>
#include "bind_shared.h"

#include "ooc/chunk_cache.h"
#include "ooc/export.h"
#include "ooc/import/importer.h"
#include "ops/mesh_info.h"
#include "ops/select.h"

namespace meshpipe::python {

namespace {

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
      "Open a store. memory (\"1G\", \"512M\"; default: MESHPIPE_MEMORY_BUDGET or half the\n"
      "available RAM) bounds the peak memory of everything done on it: its chunk cache and\n"
      "the working sets of every operation (simplify, selections, delete, compare, export)\n"
      "share it, so that a script's peak stays within memory beyond the interpreter's own.");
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
        // (the export reads the store on its own: the cache gives up the work share for it)
        MemoryBudget& mb = p.mesh->memory_budget();
        MemoryBudget::Lease lease = mb.lease_up_to("export", mb.work_available());
        ExportOptions o;
        o.memory_budget = lease.bytes();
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
  add_chunked_selection_api(c);
  bind_chunked_properties(m, c);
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
  bind_simplify(m);
  bind_compare_api(m);
  add_mesh_selection_api(mesh);
  mesh.def(
      "commit", [](HalfedgeMesh&) {},
      "Nothing to publish for an in-memory mesh (save() writes a file); here so that a script\n"
      "runs unchanged on a Mesh and on a ChunkedMesh.");
  mesh.def(
      "n_chunks", [](const HalfedgeMesh&) { return 1; }, "1: an in-memory mesh is one chunk.");
}

}  // namespace meshpipe::python
