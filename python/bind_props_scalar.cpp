// Property bindings for the scalar types (int, float, double) of every element kind, and the
// untyped per-kind calls (has_/remove_/get_<kind>_property, <kind>_properties...).
#include "bind_properties.h"

namespace meshpipe::python {

namespace {

/// The property called `name` as an object of its own type's class, or None.
template <class H>
py::object get_any(const HalfedgeMesh& m, const std::string& name) {
  if (is_internal_name(name)) return py::none();
  auto a = KindProps<H>::container(m).find(name);
  if (!a) return py::none();
  py::object out = py::none();
  visit_property_type(
      a->type(), [&](auto v) { out = py::cast(KindProps<H>::template get<decltype(v)>(m, name)); });
  return out;
}

template <class H>
void bind_untyped(MeshClass& c) {
  const std::string kind = KindName<H>::lower;
  c.def(("has_" + kind + "_property").c_str(),
        [](const HalfedgeMesh& m, const std::string& name) {
          return !is_internal_name(name) && KindProps<H>::container(m).find(name) != nullptr;
        },
        py::arg("name"),
        ("True if the mesh has a " + kind + " property `name` of any type.").c_str());
  c.def(("remove_" + kind + "_property").c_str(),
        [](HalfedgeMesh& m, const std::string& name) {
          if (is_internal_name(name)) return false;
          return KindProps<H>::remove(m, name);
        },
        py::arg("name"),
        ("Remove the " + kind + " property `name` whatever its type; False if there is none.")
            .c_str());
  c.def(("get_" + kind + "_property").c_str(), &get_any<H>, py::arg("name"),
        ("The " + kind + " property `name` as an object of its type's class (e.g. " +
         property_class_name<H, float>() + "), or None.")
            .c_str());
  c.def((kind + "_property_type").c_str(),
        [](const HalfedgeMesh& m, const std::string& name) -> py::object {
          if (is_internal_name(name)) return py::none();
          auto a = KindProps<H>::container(m).find(name);
          if (!a) return py::none();
          return py::str(property_type_name(a->type()));
        },
        py::arg("name"),
        ("Type name (\"int\", \"float\", \"double\", \"vec2\", \"vec3\", \"vec4\") of the " + kind +
         " property `name`, or None if there is none.")
            .c_str());
  c.def(
      (kind + "_properties").c_str(), [](const HalfedgeMesh& m) { return KindProps<H>::names(m); },
      ("Names of the " + kind + " properties, in creation order (internal ones hidden).").c_str());
}

}  // namespace

void bind_scalar_properties(py::module_& m, MeshClass& mesh) {
  bind_properties_of_types<int32_t, float, double>(m, mesh);
  bind_untyped<Vertex>(mesh);
  bind_untyped<Halfedge>(mesh);
  bind_untyped<Edge>(mesh);
  bind_untyped<Face>(mesh);
}

}  // namespace meshpipe::python
