// mp.Camera: the view of the camera selections and the viewer (core/camera.h). Its repr is a
// Python expression that rebuilds it bit for bit (floats as Python's repr prints them), so
// that a selection the viewer echoes can be replayed from a script.
#include <pybind11/numpy.h>
#include <pybind11/operators.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <string>

#include "bind.h"
#include "core/camera.h"

namespace meshpipe::python {

namespace {

std::string float_repr(double x) {
  return py::repr(py::float_(x));
}

std::string vec_repr(const Vec3& v) {
  return "(" + float_repr(v.x()) + ", " + float_repr(v.y()) + ", " + float_repr(v.z()) + ")";
}

std::string camera_repr(const Camera& c) {
  return "mp.Camera(eye=" + vec_repr(c.eye) + ", target=" + vec_repr(c.target) +
         ", up=" + vec_repr(c.up) + ", fov_y=" + float_repr(c.fov_y) +
         ", width=" + std::to_string(c.width) + ", height=" + std::to_string(c.height) +
         ", near=" + float_repr(c.near) + ", far=" + float_repr(c.far) +
         ", orthographic=" + (c.orthographic ? "True" : "False") +
         ", ortho_height=" + float_repr(c.ortho_height) + ")";
}

py::tuple vec_tuple(const Vec3& v) {
  return py::make_tuple(v.x(), v.y(), v.z());
}

Camera make_camera(const Vec3& eye, const Vec3& target, const Vec3& up, double fov_y, int width,
                   int height, double near, double far, bool orthographic, double ortho_height) {
  Camera c;
  c.eye = eye;
  c.target = target;
  c.up = up;
  c.fov_y = fov_y;
  c.width = width;
  c.height = height;
  c.near = near;
  c.far = far;
  c.orthographic = orthographic;
  c.ortho_height = ortho_height;
  c.validate();
  return c;
}

py::dict to_dict(const Camera& c) {
  py::dict d;
  d["eye"] = vec_tuple(c.eye);
  d["target"] = vec_tuple(c.target);
  d["up"] = vec_tuple(c.up);
  d["fov_y"] = c.fov_y;
  d["width"] = c.width;
  d["height"] = c.height;
  d["near"] = c.near;
  d["far"] = c.far;
  d["orthographic"] = c.orthographic;
  d["ortho_height"] = c.ortho_height;
  return d;
}

Camera from_dict(const py::dict& d) {
  static const char* keys[] = {"eye",    "target", "up",  "fov_y",        "width",
                               "height", "near",   "far", "orthographic", "ortho_height"};
  for (auto item : d) {
    const std::string k = py::str(item.first);
    bool known = false;
    for (const char* x : keys) known |= k == x;
    if (!known) throw py::value_error("Camera.from_dict: unknown field '" + k + "'");
  }
  Camera c;
  auto get = [&](const char* k, auto& v) {
    if (d.contains(k)) v = d[k].cast<std::decay_t<decltype(v)>>();
  };
  get("eye", c.eye);
  get("target", c.target);
  get("up", c.up);
  get("fov_y", c.fov_y);
  get("width", c.width);
  get("height", c.height);
  get("near", c.near);
  get("far", c.far);
  get("orthographic", c.orthographic);
  get("ortho_height", c.ortho_height);
  c.validate();
  return c;
}

}  // namespace

void bind_camera(py::module_& m) {
  py::class_<Camera> c(
      m, "Camera",
      "A perspective or orthographic view: what the lasso and click selections and the viewer\n"
      "take. Screen coordinates are pixels, origin at the top-left corner of the image, x to\n"
      "the right, y down, pixel centres at +0.5 (GLFW's cursor). near/far 0: fitted to the\n"
      "mesh; ortho_height 0: the perspective view's height at the target's distance.\n"
      "repr(camera) rebuilds the same camera bit for bit (with `import meshpipe as mp`).");
  c.def(py::init(&make_camera), py::arg("eye") = Vec3(0, 0, 1), py::arg("target") = Vec3(0, 0, 0),
        py::arg("up") = Vec3(0, 1, 0), py::arg("fov_y") = 45.0, py::arg("width") = 1280,
        py::arg("height") = 720, py::arg("near") = 0.0, py::arg("far") = 0.0,
        py::arg("orthographic") = false, py::arg("ortho_height") = 0.0,
        "Camera(eye=(0, 0, 1), target=(0, 0, 0), up=(0, 1, 0), fov_y=45.0, width=1280,\n"
        "       height=720, near=0, far=0, orthographic=False, ortho_height=0)\n"
        "ValueError naming the field for a non-finite value, eye == target, up parallel to the\n"
        "view direction, fov_y outside (0, 180), a size under 1 pixel, negative near/far/\n"
        "ortho_height or far <= near.");
  auto field = [&](const char* name, auto member, const char* doc) {
    c.def_property(
        name, [member](const Camera& x) { return x.*member; },
        [member](Camera& x, std::decay_t<decltype(Camera{}.*member)> v) {
          Camera y = x;
          y.*member = v;
          y.validate();
          x = y;
        },
        doc);
  };
  field("eye", &Camera::eye, "The eye point (Vec3).");
  field("target", &Camera::target, "The point looked at (Vec3).");
  field("up", &Camera::up, "The image's upward direction (Vec3; not parallel to the view).");
  field("fov_y", &Camera::fov_y, "Vertical field of view, degrees.");
  field("width", &Camera::width, "Image width, pixels.");
  field("height", &Camera::height, "Image height, pixels.");
  field("near", &Camera::near, "Near clipping distance (0: fitted).");
  field("far", &Camera::far, "Far clipping distance (0: fitted).");
  field("orthographic", &Camera::orthographic, "Orthographic instead of perspective.");
  field("ortho_height", &Camera::ortho_height, "Orthographic view height (0: from fov_y).");
  c.def_property_readonly(
      "position", [](const Camera& x) { return x.eye; }, "The eye point (as eye).");
  c.def_property_readonly(
      "rotation",
      [](const Camera& x) {
        const Eigen::Quaterniond q = x.rotation();
        return py::make_tuple(q.w(), q.x(), q.y(), q.z());
      },
      "The camera-to-world rotation as a unit quaternion (w, x, y, z); camera space looks\n"
      "down -z with +y up, as OpenGL's.");
  c.def_property_readonly("forward", &Camera::forward, "Unit view direction.");
  c.def_property_readonly("right", &Camera::right, "Unit image-right direction.");
  c.def_property_readonly("true_up", &Camera::true_up, "Unit image-up direction.");
  c.def(
      "project",
      [](const Camera& x, py::array_t<double, py::array::c_style | py::array::forcecast> pts) {
        if (pts.ndim() == 1 && pts.shape(0) == 3)
          pts = pts.reshape({py::ssize_t(1), py::ssize_t(3)});
        if (pts.ndim() != 2 || pts.shape(1) != 3)
          throw py::value_error("project: points must be an (n, 3) array");
        const py::ssize_t n = pts.shape(0);
        py::array_t<double> px({n, py::ssize_t(2)}), depth(n);
        auto P = pts.unchecked<2>();
        auto X = px.mutable_unchecked<2>();
        auto D = depth.mutable_unchecked<1>();
        {
          py::gil_scoped_release release;
          for (py::ssize_t i = 0; i < n; ++i) {
            double d = 0;
            const Vec2 s = x.project(Vec3(P(i, 0), P(i, 1), P(i, 2)), &d);
            X(i, 0) = s.x();
            X(i, 1) = s.y();
            D(i) = d;
          }
        }
        return py::make_tuple(px, depth);
      },
      py::arg("points"),
      "project(points) -> (pixels (n, 2), depth (n,)): screen positions and distances along\n"
      "the view direction (<= 0: behind the eye; a perspective projection of such a point is\n"
      "NaN).");
  c.def(
      "ray",
      [](const Camera& x, double sx, double sy) {
        if (!std::isfinite(sx) || !std::isfinite(sy))
          throw py::value_error("ray: the screen point is not finite");
        Vec3 o, d;
        x.ray(sx, sy, &o, &d);
        return py::make_tuple(o, d);
      },
      py::arg("x"), py::arg("y"),
      "ray(x, y) -> (origin, direction): the ray through screen point (x, y) (pixels; points\n"
      "outside the image are allowed), direction of unit length.");
  c.def("to_dict", &to_dict, "The fields as a dict (from_dict rebuilds the camera).");
  c.def_static("from_dict", &from_dict, py::arg("d"),
               "The camera of a to_dict() result (missing fields take their defaults; an\n"
               "unknown one is a ValueError).");
  c.def("__repr__", &camera_repr);
  c.def(py::self == py::self);
  c.def(py::self != py::self);
  c.def(py::pickle([](const Camera& x) { return to_dict(x); },
                   [](const py::dict& d) { return from_dict(d); }));
}

}  // namespace meshpipe::python
