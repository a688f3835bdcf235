// compare(a, b): the Metro-style surface distance between two meshes or stores.
#include <pybind11/functional.h>
#include <pybind11/numpy.h>

#include "bind_shared.h"
#include "ops/compare.h"

namespace meshpipe::python {

namespace {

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
      "memory: the whole comparison's memory, both meshes' caches and query structures\n"
      "  ('1G'; '' = the smaller of the two meshes' budgets).\n"
      "Returns {'a_to_b', 'b_to_a', 'symmetric': {samples, edge_samples, max, mean, rms, max_at},\n"
      "'diagonal': of both bounding boxes (the relative unit), 'seconds', 'text': the report}.");
}

/// The options simplify() and simplify_file() share.

}  // namespace

void bind_compare_api(py::module_& m) {
  bind_compare(m);
}

}  // namespace meshpipe::python
