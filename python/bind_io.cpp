// File I/O: load / load_with_report / save, and Mesh.load / Mesh.save. The GIL is released
// while files are read or written.
#include <pybind11/stl/filesystem.h>

#include <memory>
#include <optional>

#include "bind.h"
#include "ooc/io/mesh_io.h"

namespace meshpipe::python {

namespace {

py::dict read_stats_dict(const ReadStats& s) {
  py::dict d;
  d["vertices"] = s.vertices;
  d["faces"] = s.faces;
  d["skipped_faces"] = s.skipped_faces;
  d["skipped_vertices"] = s.skipped_vertices;
  d["ignored_lines"] = s.ignored_lines;
  d["skipped_elements"] = s.skipped_elements;
  d["tristrips"] = s.tristrips;
  d["bytes"] = s.bytes;
  d["warnings"] = s.warnings;
  return d;
}

/// Read `path` into a new Python Mesh with `build_report` and `read_stats` attached.
py::object load(const std::filesystem::path& path, bool lenient, py::object progress) {
  ReadOptions options;
  options.lenient = lenient;
  // An exception raised by the Python callback cancels the load and is re-raised as is.
  std::shared_ptr<py::error_already_set> callback_error;
  if (!progress.is_none()) {
    options.progress = [&progress, &callback_error](double fraction) -> bool {
      py::gil_scoped_acquire gil;
      if (callback_error) return false;
      try {
        py::object r = progress(fraction);
        return r.is_none() || PyObject_IsTrue(r.ptr()) == 1;
      } catch (py::error_already_set& e) {
        callback_error = std::make_shared<py::error_already_set>(std::move(e));
        return false;
      }
    };
  }
  std::optional<LoadResult> result;
  try {
    py::gil_scoped_release release;
    result.emplace(load_mesh(path.string(), options));
  } catch (const Cancelled&) {
    if (callback_error) throw py::error_already_set(*callback_error);
    throw;
  }
  if (callback_error) throw py::error_already_set(*callback_error);
  py::object mesh = py::cast(std::move(result->mesh));
  mesh.attr("build_report") = build_report_dict(result->build);
  mesh.attr("read_stats") = read_stats_dict(result->read);
  return mesh;
}

void save(const HalfedgeMesh& mesh, const std::filesystem::path& path,
          const std::string& ply_format, bool stl_binary) {
  WriteOptions options;
  options.ply_format = ply_format;
  options.stl_binary = stl_binary;
  save_mesh(mesh, path.string(), options);
}

constexpr const char* kLoadDoc =
    "Read a .ply, .obj or .stl file (format from the extension) into a Mesh.\n\n"
    "Non-manifold parts are split and faces with a repeated vertex dropped; what was found\n"
    "and repaired is in `mesh.build_report` (a dict), what the reader counted in\n"
    "`mesh.read_stats`. File attributes become properties (normals, colors, texcoords...).\n"
    "lenient: skip bad faces and NaN/Inf vertices (counted in read_stats) instead of failing.\n"
    "progress: optional callable(fraction in [0, 1]); returning False cancels\n"
    "(KeyboardInterrupt); an exception it raises aborts the load and propagates.\n"
    "Raises OSError if the file cannot be read, FormatError (a ValueError) if it is\n"
    "malformed, ValueError for an unknown extension.";

constexpr const char* kSaveDoc =
    "Write the mesh to `path`, format from the extension (.ply, .obj, .stl), with every\n"
    "attribute the format can hold. ply_format: \"ascii\", \"binary_little_endian\",\n"
    "\"binary_big_endian\" or \"\" (keep the source's PLY encoding, else binary little\n"
    "endian). stl_binary: binary (default) or ascii STL. Raises OSError if the file cannot\n"
    "be written, ValueError for an unknown extension or bad options.";

}  // namespace

void bind_io(py::module_& m, MeshClass& mesh) {
  m.def("load", &load, py::arg("path"), py::arg("lenient") = false,
        py::arg("progress") = py::none(), kLoadDoc);
  m.def(
      "load_with_report",
      [](const std::filesystem::path& path, bool lenient, py::object progress) {
        py::object mesh = load(path, lenient, std::move(progress));
        return py::make_tuple(mesh, mesh.attr("build_report"));
      },
      py::arg("path"), py::arg("lenient") = false, py::arg("progress") = py::none(),
      "load(), returning (mesh, build_report) where build_report is the dict also attached\n"
      "as mesh.build_report.");
  m.def("save", &save, py::arg("mesh"), py::arg("path"), py::arg("ply_format") = "",
        py::arg("stl_binary") = true, py::call_guard<py::gil_scoped_release>(), kSaveDoc);
  mesh.def_static("load", &load, py::arg("path"), py::arg("lenient") = false,
                  py::arg("progress") = py::none(), kLoadDoc);
  mesh.def("save", &save, py::arg("path"), py::arg("ply_format") = "", py::arg("stl_binary") = true,
           py::call_guard<py::gil_scoped_release>(), kSaveDoc);
}

}  // namespace meshpipe::python
