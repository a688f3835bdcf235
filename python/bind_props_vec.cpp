// Property bindings for the vector types (vec2, vec3, vec4) of every element kind.
#include "bind_properties.h"

namespace meshpipe::python {

void bind_vec_properties(py::module_& m, MeshClass& mesh) {
  bind_properties_of_types<Vec2, Vec3, Vec4>(m, mesh);
}

}  // namespace meshpipe::python
