// Vec2/Vec3/Vec4 (Eigen double vectors) as Python classes, BBox, distance().
#include <pybind11/numpy.h>

#include <charconv>

#include "bind.h"

namespace meshpipe::python {

namespace {

template <int N>
using VecN = Eigen::Matrix<double, N, 1>;

/// Shortest text that reads back as the same double ("1", "0.1", "1e+300").
std::string format_number(double x) {
  char buf[64];
  auto r = std::to_chars(buf, buf + sizeof(buf), x);
  return std::string(buf, r.ptr);
}

template <int N>
std::string vec_name() {
  return "Vec" + std::to_string(N);
}

template <int N>
std::string vec_repr(const VecN<N>& v) {
  std::string s = vec_name<N>() + "(";
  for (int i = 0; i < N; ++i) s += (i ? ", " : "") + format_number(v[i]);
  return s + ")";
}

/// A VecN from any iterable of exactly N numbers (tuple, list, numpy array, another Vec).
template <int N>
VecN<N> from_iterable(py::handle obj) {
  VecN<N> v;
  int k = 0;
  for (py::handle item : obj) {
    if (k == N)
      throw py::value_error(vec_name<N>() + " needs exactly " + std::to_string(N) +
                            " components, got more");
    if (!PyNumber_Check(item.ptr()) || PyUnicode_Check(item.ptr()) || PyBytes_Check(item.ptr()))
      throw py::type_error(vec_name<N>() + " components must be numbers, got " +
                           std::string(py::str(py::type::handle_of(item).attr("__name__"))));
    v[k++] = item.cast<double>();
  }
  if (k != N)
    throw py::value_error(vec_name<N>() + " needs exactly " + std::to_string(N) +
                          " components, got " + std::to_string(k));
  return v;
}

template <int N>
int component_index(py::ssize_t i) {
  if (i < 0) i += N;
  if (i < 0 || i >= N) throw py::index_error(vec_name<N>() + " index out of range");
  return static_cast<int>(i);
}

template <int N>
void bind_vec_n(py::module_& m, const char* doc) {
  using V = VecN<N>;
  static_assert(sizeof(V) == N * sizeof(double), "VecN must be N packed doubles");
  const std::string name = vec_name<N>();
  py::class_<V> c(m, name.c_str(), doc);

  c.def(py::init([]() -> V { return V::Zero(); }), "The zero vector.");
  if constexpr (N == 2)
    c.def(py::init([](double x, double y) { return V(x, y); }), py::arg("x"), py::arg("y"),
          "From components.");
  if constexpr (N == 3)
    c.def(py::init([](double x, double y, double z) { return V(x, y, z); }), py::arg("x"),
          py::arg("y"), py::arg("z"), "From components.");
  if constexpr (N == 4)
    c.def(py::init([](double x, double y, double z, double w) { return V(x, y, z, w); }),
          py::arg("x"), py::arg("y"), py::arg("z"), py::arg("w"), "From components.");
  c.def(py::init([](const V& o) { return V(o); }), py::arg("other"), "Copy.");
  c.def(py::init([](py::iterable it) { return from_iterable<N>(it); }), py::arg("values"),
        ("From an iterable of exactly " + std::to_string(N) +
         " numbers (tuple, list, numpy array). Raises ValueError on a wrong length.")
            .c_str());
  // Wherever a VecN is expected, a tuple, list or numpy array of N numbers is accepted.
  py::implicitly_convertible<py::tuple, V>();
  py::implicitly_convertible<py::list, V>();
  py::implicitly_convertible<py::array, V>();

  const char* names[4] = {"x", "y", "z", "w"};
  for (int i = 0; i < N; ++i) {
    c.def_property(
        names[i], [i](const V& v) { return v[i]; }, [i](V& v, double x) { v[i] = x; },
        (std::string("Component ") + std::to_string(i) + ".").c_str());
  }

  c.def(
      "__len__", [](const V&) { return N; }, "Number of components.");
  c.def(
      "__getitem__", [](const V& v, py::ssize_t i) { return v[component_index<N>(i)]; },
      py::arg("i"), "Component i (negative counts from the end); IndexError out of range.");
  c.def(
      "__setitem__", [](V& v, py::ssize_t i, double x) { v[component_index<N>(i)] = x; },
      py::arg("i"), py::arg("value"), "Set component i.");
  c.def(
      "__iter__", [](const V& v) { return py::make_iterator(v.data(), v.data() + N); },
      py::keep_alive<0, 1>(), "Iterate over the components.");

  c.def(
      "__add__", [](const V& a, const V& b) -> V { return a + b; }, py::is_operator(),
      "Component-wise sum.");
  c.def(
      "__radd__", [](const V& a, const V& b) -> V { return b + a; }, py::is_operator(),
      "Component-wise sum (sequence + Vec).");
  c.def(
      "__sub__", [](const V& a, const V& b) -> V { return a - b; }, py::is_operator(),
      "Component-wise difference.");
  c.def(
      "__rsub__", [](const V& a, const V& b) -> V { return b - a; }, py::is_operator(),
      "Component-wise difference (sequence - Vec).");
  c.def(
      "__mul__", [](const V& a, double s) -> V { return a * s; }, py::is_operator(),
      "Scaled by a number.");
  c.def(
      "__rmul__", [](const V& a, double s) -> V { return a * s; }, py::is_operator(),
      "Scaled by a number.");
  c.def(
      "__truediv__", [](const V& a, double s) -> V { return a / s; }, py::is_operator(),
      "Divided by a number.");
  c.def(
      "__neg__", [](const V& a) -> V { return -a; }, py::is_operator(), "The opposite vector.");
  c.def(
      "__eq__", [](const V& a, const V& b) { return a == b; }, py::is_operator(),
      "Exact component-wise equality.");
  c.def(
      "__ne__", [](const V& a, const V& b) { return a != b; }, py::is_operator(), "Not __eq__.");
  c.def("__repr__", &vec_repr<N>, "\"Vec3(1, 2, 3)\": shortest round-trip digits.");

  c.def(
      "norm", [](const V& v) { return v.norm(); }, "Euclidean length.");
  c.def(
      "squared_norm", [](const V& v) { return v.squaredNorm(); }, "Squared Euclidean length.");
  c.def(
      "normalized", [](const V& v) -> V { return v.normalized(); },
      "This vector scaled to length 1 (the zero vector stays zero).");
  c.def(
      "dot", [](const V& a, const V& b) { return a.dot(b); }, py::arg("other"), "Dot product.");
  if constexpr (N == 3)
    c.def(
        "cross", [](const V& a, const V& b) -> V { return a.cross(b); }, py::arg("other"),
        "Cross product.");

  c.def(
      "to_numpy",
      [](const V& v) {
        py::array_t<double> a(N);
        std::copy(v.data(), v.data() + N, a.mutable_data());
        return a;
      },
      "A new float64 numpy array of shape (N,) (a copy).");
  c.def(
      "__array__",
      [](const V& v, py::object dtype, py::object /*copy*/) {
        py::array_t<double> a(N);
        std::copy(v.data(), v.data() + N, a.mutable_data());
        if (dtype.is_none()) return py::object(a);
        return py::object(a.attr("astype")(dtype));
      },
      py::arg("dtype") = py::none(), py::arg("copy") = py::none(),
      "numpy conversion (numpy.asarray(v)); always a copy.");
  c.def_static(
      "from_numpy", [](py::array a) { return from_iterable<N>(a); }, py::arg("array"),
      "From a numpy array of shape (N,).");
  c.def(
      "tolist",
      [](const V& v) {
        py::list l;
        for (int i = 0; i < N; ++i) l.append(v[i]);
        return l;
      },
      "The components as a list of floats.");
  c.def(
      "copy", [](const V& v) { return V(v); }, "A copy.");
  c.def(
      "__copy__", [](const V& v) { return V(v); }, "A copy.");
  c.def(
      "__deepcopy__", [](const V& v, py::object) { return V(v); }, py::arg("memo"), "A copy.");
  c.def(py::pickle(
      [](const V& v) {
        py::tuple t(N);
        for (int i = 0; i < N; ++i) t[i] = v[i];
        return t;
      },
      [](py::tuple t) { return from_iterable<N>(t); }));

  m.def(
      "distance", [](const V& a, const V& b) { return (a - b).norm(); }, py::arg("a"), py::arg("b"),
      ("Euclidean distance between two " + name + " points.").c_str());
}

}  // namespace

void bind_vec(py::module_& m) {
  bind_vec_n<2>(m, "2D vector of doubles (texture coordinates...).");
  bind_vec_n<3>(m, "3D vector of doubles (positions, normals, colors).");
  bind_vec_n<4>(m, "4D vector of doubles (RGBA colors...).");

  py::class_<BBox>(m, "BBox", "Axis-aligned bounding box; empty when min > max.")
      .def(py::init<>(), "An empty box (min = +inf, max = -inf).")
      .def(py::init([](const Vec3& lo, const Vec3& hi) {
             BBox b;
             b.min = lo;
             b.max = hi;
             return b;
           }),
           py::arg("min"), py::arg("max"), "From its corners.")
      .def_readwrite("min", &BBox::min, "Lower corner.")
      .def_readwrite("max", &BBox::max, "Upper corner.")
      .def("is_empty", &BBox::empty, "True if the box holds no point.")
      .def("diagonal", &BBox::diagonal, "Length of the diagonal (0 for an empty box).")
      .def(
          "center", [](const BBox& b) -> Vec3 { return (b.min + b.max) / 2; }, "Center point.")
      .def(
          "add", [](BBox& b, const Vec3& p) { b.add(p); }, py::arg("point"), "Grow to hold p.")
      .def(
          "add", [](BBox& b, const BBox& o) { b.add(o); }, py::arg("box"),
          "Grow to hold another box.")
      .def(
          "__iter__", [](const BBox& b) { return py::iter(py::make_tuple(b.min, b.max)); },
          "Iterate (min, max), so that `lo, hi = mesh.bounds()` works.")
      .def(
          "__repr__",
          [](const BBox& b) {
            return "BBox(min=" + vec_repr<3>(b.min) + ", max=" + vec_repr<3>(b.max) + ")";
          },
          "\"BBox(min=Vec3(...), max=Vec3(...))\".");
}

}  // namespace meshpipe::python
