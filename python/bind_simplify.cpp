// MeshSimplification: simplify (a Mesh or a ChunkedMesh in place) and simplify_file (files
// and stores by name, within a memory budget).
#include <pybind11/functional.h>
#include <pybind11/numpy.h>

#include "bind_shared.h"
#include "ops/simplify.h"
#include "ops/simplify_file.h"

namespace meshpipe::python {

namespace {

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

void bind_simplify(py::module_& m) {
  bind_simplification(m);
}

}  // namespace meshpipe::python
