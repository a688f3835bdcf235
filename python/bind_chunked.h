// The Python ChunkedMesh object, shared by the binding files of the chunked API.
#pragma once

#include <memory>
#include <string>

#include "bind.h"
#include "ooc/chunked_mesh.h"

namespace meshpipe::python {

/// The Python ChunkedMesh: the mesh is shared so that selections, properties and arrays handed
/// to Python keep it alive.
struct PyChunked {
  std::shared_ptr<ChunkedMesh> mesh;
  std::string path;
};

/// The Selection classes (bind_selection.cpp).
void bind_selection(py::module_& m);
/// The selection API on Mesh and on ChunkedMesh (bind_selection.cpp).
void add_mesh_selection_api(MeshClass& c);
void add_chunked_selection_api(py::class_<PyChunked>& c);
/// MeshSimplification (bind_simplify.cpp).
void bind_simplify(py::module_& m);
/// compare (bind_compare.cpp).
void bind_compare_api(py::module_& m);

/// Properties of a ChunkedMesh (bind_chunked_props.cpp).
void bind_chunked_properties(py::module_& m, py::class_<PyChunked>& mesh);

}  // namespace meshpipe::python
