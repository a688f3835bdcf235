// The _meshpipe extension module: exception translation and the order of the bindings.
#include <pybind11/numpy.h>

#include "bind.h"

#ifndef MESHPIPE_VERSION
#define MESHPIPE_VERSION "0.0.0"
#endif

namespace meshpipe::python {

namespace {
// Python exception types created by the module. Deliberately leaked (never decref'd): a static
// py::object would be released after the interpreter is gone.
PyObject* g_topology_error = nullptr;
PyObject* g_format_error = nullptr;

PyObject* new_exception(py::module_& m, const char* name, PyObject* base, const char* doc) {
  std::string full = std::string("meshpipe.") + name;
  PyObject* type = PyErr_NewExceptionWithDoc(full.c_str(), doc, base, nullptr);
  if (!type) throw py::error_already_set();
  m.add_object(name, py::handle(type));  // the module gets its own reference
  return type;
}
}  // namespace

void bind_exceptions(py::module_& m) {
  g_topology_error = new_exception(
      m, "TopologyError", PyExc_ValueError,
      "A face cannot be added (or an operation done) without breaking the halfedge structure.\n"
      "Subclass of ValueError.");
  g_format_error = new_exception(
      m, "FormatError", PyExc_ValueError,
      "A file is malformed. The message names the file and the line or byte offset; the\n"
      "attributes `file` and `where` hold them separately. Subclass of ValueError.");

  // Most derived first. OutOfRange -> IndexError, BufferInUse -> BufferError,
  // InvalidArgument -> ValueError, IoError -> OSError,
  // BudgetError -> MemoryError, Cancelled -> KeyboardInterrupt, other meshpipe errors ->
  // RuntimeError.
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const TopologyError& e) {
      PyErr_SetString(g_topology_error, e.what());
    } catch (const FormatError& e) {
      py::object exc = py::reinterpret_borrow<py::object>(g_format_error)(e.what());
      exc.attr("file") = e.file();
      exc.attr("where") = e.where();
      PyErr_SetObject(g_format_error, exc.ptr());
    } catch (const OutOfRange& e) {
      PyErr_SetString(PyExc_IndexError, e.what());
    } catch (const BufferInUse& e) {
      PyErr_SetString(PyExc_BufferError, e.what());
    } catch (const InvalidArgument& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    } catch (const IoError& e) {
      PyErr_SetString(PyExc_OSError, e.what());
    } catch (const BudgetError& e) {
      PyErr_SetString(PyExc_MemoryError, e.what());
    } catch (const Cancelled& e) {
      PyErr_SetString(PyExc_KeyboardInterrupt, e.what());
    } catch (const Error& e) {
      PyErr_SetString(PyExc_RuntimeError, e.what());
    } catch (const py::cast_error& e) {
      // an argument of the wrong type met inside a binding (x.cast<T>()): the caller's error
      PyErr_SetString(PyExc_TypeError, e.what());
    }
  });
}

}  // namespace meshpipe::python

PYBIND11_MODULE(_meshpipe, m) {
  using namespace meshpipe::python;
  m.doc() =
      "MeshPipe core bindings: Vec2/Vec3/Vec4, element handles, the halfedge Mesh with typed\n"
      "properties, and mesh file I/O. Import the `meshpipe` package rather than this module.";
  m.attr("__version__") = MESHPIPE_VERSION;
  // numpy and pybind11's table of its C API are set up here, while this thread holds the GIL
  // and nothing else runs: done lazily by the first array a TBB worker makes, the import
  // released the GIL half way and raced (and deadlocked) with the other workers.
  py::module_::import("numpy");
  (void)py::detail::npy_api::get();
  (void)py::dtype::of<double>();
  bind_exceptions(m);
  bind_vec(m);
  bind_camera(m);
  bind_handles(m);
  MeshClass mesh = bind_mesh(m);
  bind_scalar_properties(m, mesh);
  bind_vec_properties(m, mesh);
  bind_io(m, mesh);
  bind_chunked(m, mesh);
}
