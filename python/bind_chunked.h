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

/// Properties of a ChunkedMesh (bind_chunked_props.cpp).
void bind_chunked_properties(py::module_& m, py::class_<PyChunked>& mesh);

}  // namespace meshpipe::python
