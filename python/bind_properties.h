// Templates generating the property bindings (Listing 4) for every element kind x value type:
// the property classes (VertexFloatProperty, EdgeVec3Property, ...) and the five Mesh methods
//   add_<kind>_<type>_property(name, default_value)   get_<kind>_<type>_property(name)
//   remove_<kind>_<type>_property(property)           has_<kind>_<type>_property(name)
//   <kind>_<type>_property(name, def_val)             (get or add)
// Included by bind_props_scalar.cpp (int, float, double) and bind_props_vec.cpp (vec2..4), so
// that each file instantiates half of them.
#pragma once

#include <pybind11/numpy.h>

#include "bind.h"
#include "bind_guard.h"

namespace meshpipe::python {

/// Compile-time facts about a property value type.
template <class T>
struct TypeName;
template <>
struct TypeName<int32_t> {
  static constexpr const char* lower = "int";
  static constexpr const char* title = "Int";
  static constexpr int components = 1;
};
template <>
struct TypeName<float> {
  static constexpr const char* lower = "float";
  static constexpr const char* title = "Float";
  static constexpr int components = 1;
};
template <>
struct TypeName<double> {
  static constexpr const char* lower = "double";
  static constexpr const char* title = "Double";
  static constexpr int components = 1;
};
template <>
struct TypeName<Vec2> {
  static constexpr const char* lower = "vec2";
  static constexpr const char* title = "Vec2";
  static constexpr int components = 2;
};
template <>
struct TypeName<Vec3> {
  static constexpr const char* lower = "vec3";
  static constexpr const char* title = "Vec3";
  static constexpr int components = 3;
};
template <>
struct TypeName<Vec4> {
  static constexpr const char* lower = "vec4";
  static constexpr const char* title = "Vec4";
  static constexpr int components = 4;
};

template <class T>
T zero_value() {
  if constexpr (TypeName<T>::components == 1)
    return T(0);
  else
    return T::Zero();
}

/// Names with this prefix are the mesh's own arrays (positions, connectivity): never shown.
inline bool is_internal_name(const std::string& name) {
  return name.compare(0, 3, "mp:") == 0;
}

/// The mesh's per-kind property API, selected by handle type.
template <class H>
struct KindProps;

#define MESHPIPE_KIND_PROPS(H, kind)                                                               \
  template <>                                                                                      \
  struct KindProps<H> {                                                                            \
    template <class T>                                                                             \
    static Property<H, T> add(HalfedgeMesh& m, const std::string& n, const T& d) {                 \
      return m.add_##kind##_property<T>(n, d);                                                     \
    }                                                                                              \
    template <class T>                                                                             \
    static Property<H, T> get(const HalfedgeMesh& m, const std::string& n) {                       \
      return m.get_##kind##_property<T>(n);                                                        \
    }                                                                                              \
    template <class T>                                                                             \
    static Property<H, T> get_or_add(HalfedgeMesh& m, const std::string& n, const T& d) {          \
      return m.kind##_property<T>(n, d);                                                           \
    }                                                                                              \
    template <class T>                                                                             \
    static bool remove(HalfedgeMesh& m, const Property<H, T>& p) {                                 \
      return m.remove_##kind##_property<T>(p);                                                     \
    }                                                                                              \
    static bool remove(HalfedgeMesh& m, const std::string& n) {                                    \
      return m.remove_##kind##_property(n);                                                        \
    }                                                                                              \
    static std::vector<std::string> names(const HalfedgeMesh& m) { return m.kind##_properties(); } \
    static const PropertyContainer& container(const HalfedgeMesh& m) {                             \
      return m.kind##_property_container();                                                        \
    }                                                                                              \
  };

MESHPIPE_KIND_PROPS(Vertex, vertex)
MESHPIPE_KIND_PROPS(Halfedge, halfedge)
MESHPIPE_KIND_PROPS(Edge, edge)
MESHPIPE_KIND_PROPS(Face, face)
#undef MESHPIPE_KIND_PROPS

template <class H, class T>
std::string property_class_name() {
  return std::string(KindName<H>::title) + TypeName<T>::title + "Property";
}

/// Raises KeyError if the mesh no longer holds the property's array.
template <class H, class T>
const Property<H, T>& attached(const Property<H, T>& p) {
  if (!p.array()->attached())
    throw py::key_error(property_class_name<H, T>() + " '" + p.name() +
                        "' was removed from its mesh (or the mesh was cleared, replaced or "
                        "deleted): get it from the mesh again");
  return p;
}

template <class H, class T>
T& checked(Property<H, T>& p, H h) {
  attached(p);
  if (!h.is_valid() || h.idx() >= p.vector().size())
    throw py::index_error(handle_repr(h) + " out of range of property '" + p.name() + "' (" +
                          std::to_string(p.vector().size()) + " elements)");
  return p[h];
}

/// numpy view (no copy) of a property array; the array object keeps the property alive.
template <class H, class T>
py::array property_view(const Property<H, T>& p) {
  attached(p);
  const auto& v = p.vector();
  const auto n = static_cast<py::ssize_t>(v.size());
  if constexpr (TypeName<T>::components == 1) {
    return export_view(p.array(), py::dtype::of<T>(), {n}, {static_cast<py::ssize_t>(sizeof(T))},
                       v.empty() ? nullptr : v.data(), true);
  } else {
    static_assert(sizeof(T) == TypeName<T>::components * sizeof(double));
    return export_view(
        p.array(), py::dtype::of<double>(), {n, static_cast<py::ssize_t>(TypeName<T>::components)},
        {static_cast<py::ssize_t>(sizeof(T)), static_cast<py::ssize_t>(sizeof(double))},
        v.empty() ? nullptr : v.data()->data(), true);
  }
}

/// The property class of (H, T).
template <class H, class T>
void bind_property_class(py::module_& m) {
  using P = Property<H, T>;
  const std::string kind = KindName<H>::lower, type = TypeName<T>::lower;
  const std::string cname = property_class_name<H, T>();
  const bool scalar = TypeName<T>::components == 1;
  py::class_<P> c(
      m, cname.c_str(),
      ("A " + type + " property on the " + kind + "s of a mesh, indexed by " + KindName<H>::title +
       " handles. Once the mesh drops it (remove_*, clear), using it raises KeyError.")
          .c_str());
  c.def_property_readonly(
      "name", [](const P& p) { return p.name(); }, "The property's name.");
  c.def_property_readonly(
      "kind", [](const P&) { return KindName<H>::lower; },
      ("Element kind: \"" + kind + "\".").c_str());
  c.def_property_readonly(
      "type", [](const P&) { return TypeName<T>::lower; },
      ("Value type: \"" + type + "\".").c_str());
  c.def_property_readonly(
      "default_value", [](const P& p) -> T { return p.array()->default_value(); },
      "Value of new elements.");
  c.def(
      "__len__", [](const P& p) { return attached(p).vector().size(); },
      ("Number of values (the mesh's " + std::string(KindName<H>::plural) +
       "_size(), deleted elements included).")
          .c_str());
  c.def(
      "__getitem__", [](P& p, H h) -> T { return checked(p, h); }, py::arg(KindName<H>::lower),
      scalar ? "The value of an element. IndexError for a handle out of range."
             : "The value of an element (a copy; assign to change it). IndexError out of range.");
  c.def(
      "__setitem__", [](P& p, H h, const T& value) { checked(p, h) = value; },
      py::arg(KindName<H>::lower), py::arg("value"),
      "Set the value of an element. IndexError for a handle out of range.");
  c.attr("__iter__") = py::none();  // index with handles; iterate with .tolist() or .array()
  const std::string array_doc =
      (scalar ? "The values as a 1-D numpy array that VIEWS the property (no copy): writing to "
                "it\nchanges the property."
              : "The values as an (n, " + std::to_string(TypeName<T>::components) +
                    ") float64 numpy array that VIEWS the property (no copy):\nwriting to it "
                    "changes the property.") +
      " While it exists, calls that resize the mesh's arrays\nraise BufferError (see "
      "Mesh.points()).";
  c.def("array", &property_view<H, T>, array_doc.c_str());
  c.def(
      "__array__",
      [](const P& self, py::object dtype, py::object /*copy*/) {
        py::array view = property_view<H, T>(self);
        if (dtype.is_none()) return py::object(view);
        return py::object(view.attr("astype")(dtype));
      },
      py::arg("dtype") = py::none(), py::arg("copy") = py::none(),
      "numpy.asarray(prop): the same view as array().");
  c.def(
      "tolist",
      [](const P& p) {
        py::list l;
        for (const T& v : attached(p).vector()) l.append(py::cast(v));
        return l;
      },
      "All values, in index order, as a list (copies).");
  c.def(
      "__repr__",
      [](const P& p) {
        return property_class_name<H, T>() + "('" + p.name() + "', " +
               (p.array()->attached() ? "size=" + std::to_string(p.vector().size())
                                      : std::string("removed from its mesh")) +
               ")";
      },
      "\"VertexFloatProperty('name', size=n)\".");
}

/// The five Listing-4 Mesh methods for (H, T).
template <class H, class T>
void bind_property_methods(MeshClass& c) {
  using P = Property<H, T>;
  using K = KindProps<H>;
  const std::string kind = KindName<H>::lower, type = TypeName<T>::lower;
  const std::string stem = kind + "_" + type + "_property";
  const std::string what = type + " " + kind + " property";
  c.def(("add_" + stem).c_str(),
        [](HalfedgeMesh& m, const std::string& name, const T& def) {
          check_idle(&m, "add_property", true);
          return K::template add<T>(m, name, def);
        },
        py::arg("name"), py::arg("default_value") = zero_value<T>(),
        ("Add a " + what +
         " whose values start as `default_value`. ValueError if the name is\n"
         "taken (by a property of any type), empty or reserved (prefix 'mp:').")
            .c_str());
  c.def(("get_" + stem).c_str(),
        [](const HalfedgeMesh& m, const std::string& name) -> std::optional<P> {
          if (is_internal_name(name)) return std::nullopt;
          P p = K::template get<T>(m, name);
          if (!p) return std::nullopt;
          return p;
        },
        py::arg("name"),
        ("The " + what + " called `name`, or None if there is none of that type.").c_str());
  c.def((kind + "_" + type + "_property").c_str(),
        [](HalfedgeMesh& m, const std::string& name, const T& def) {
          check_idle(&m, "get_or_add_property", true);
          return K::template get_or_add<T>(m, name, def);
        },
        py::arg("name"), py::arg("def_val") = zero_value<T>(),
        ("Get the " + what +
         " called `name`, adding it (values `def_val`) if missing.\n"
         "ValueError if the name is used by a property of another type.")
            .c_str());
  c.def(("has_" + stem).c_str(),
        [](const HalfedgeMesh& m, const std::string& name) {
          return !is_internal_name(name) && bool(K::template get<T>(m, name));
        },
        py::arg("name"), ("True if the mesh has a " + what + " called `name`.").c_str());
  c.def(("remove_" + stem).c_str(),
        [](HalfedgeMesh& m, const P& p) {
          check_idle(&m, "remove_property", true);
          // Only remove the very array `p` holds, not a newer property that took its name.
          if (!p || K::template get<T>(m, p.name()).array() != p.array()) return false;
          return K::template remove<T>(m, p);
        },
        py::arg("property"),
        ("Remove the " + what +
         " from the mesh; False if the mesh does not hold it. Using\n"
         "the Python object afterwards raises KeyError.")
            .c_str());
  c.def(("remove_" + stem).c_str(),
        [](HalfedgeMesh& m, const std::string& name) {
          check_idle(&m, "remove_property", true);
          if (is_internal_name(name) || !K::template get<T>(m, name)) return false;
          return K::remove(m, name);
        },
        py::arg("name"),
        ("Remove the " + what + " called `name`; False if there is none of that type.").c_str());
}

template <class H, class T>
void bind_property(py::module_& m, MeshClass& c) {
  bind_property_class<H, T>(m);
  bind_property_methods<H, T>(c);
}

/// (H, T) for T in Ts..., for every element kind H.
template <class... Ts>
void bind_properties_of_types(py::module_& m, MeshClass& c) {
  (bind_property<Vertex, Ts>(m, c), ...);
  (bind_property<Halfedge, Ts>(m, c), ...);
  (bind_property<Edge, Ts>(m, c), ...);
  (bind_property<Face, Ts>(m, c), ...);
}

}  // namespace meshpipe::python
