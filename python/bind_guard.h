// What keeps a Python user from racing an operation on the same mesh, and numpy views from
// dangling:
//
// - MeshUse marks a mesh (a HalfedgeMesh or ChunkedMesh, by address) as used by an operation
//   while the operation runs. The GIL is released during long operations and Python runs
//   inside their callbacks (select_*_where predicates, signal handlers), so another Python
//   thread or the callback itself can call the same mesh meanwhile. An operation that changes
//   the mesh needs it to itself; one that reads it shares it with other readers. A call that
//   does not fit raises Busy (ValueError) naming the operation in the way.
// - export_view() makes a numpy array over a property array's buffer that counts itself as an
//   export of the array; check_no_views() refuses (BufferError) to resize the arrays of a mesh
//   while such a view exists, as bytearray does.
#pragma once

#include <pybind11/numpy.h>

#include <memory>
#include <vector>

#include "bind.h"

namespace meshpipe::python {

/// How an operation uses a mesh.
enum class Use { Read, Write };

/// Registers operation `what` on `mesh` for the lifetime of the object.
/// @param mesh  the C++ mesh object (HalfedgeMesh* or ChunkedMesh*); null registers nothing
/// @param what  the Python call's name, for the error message of a refused call
/// @param use   Read: shares the mesh with other readers; Write: needs it alone
/// @throws Busy if `use` conflicts with an operation already registered on `mesh`
class MeshUse {
 public:
  MeshUse(const void* mesh, const char* what, Use use);
  ~MeshUse();
  MeshUse(const MeshUse&) = delete;
  MeshUse& operator=(const MeshUse&) = delete;

 private:
  const void* mesh_;
  Use use_;
};

/// Raises Busy if `mesh` is registered by an operation that conflicts with a short call:
/// any operation when the call changes the mesh (`write`), a changing one when it reads.
/// @param what  the call's name, for the message
void check_idle(const void* mesh, const char* what, bool write);

/// A numpy array over `data` (a buffer of property array `array`, no copy) that keeps the array
/// alive and counts as one of its exports while it lives.
/// @param shape, strides  in elements and bytes, as numpy takes them
/// @param writeable       false gives a read-only array
py::array export_view(std::shared_ptr<const BasePropertyArray> array, const py::dtype& dtype,
                      std::vector<py::ssize_t> shape, std::vector<py::ssize_t> strides,
                      const void* data, bool writeable);

/// Raises BufferInUse (BufferError) naming the arrays if a numpy view of any element array of
/// `m` exists: `what` (a call that would resize or renumber them) must wait until they are gone.
void check_no_views(const HalfedgeMesh& m, const char* what);

}  // namespace meshpipe::python
