// MeshUse, check_idle, export_view, check_no_views (see bind_guard.h).
#include "bind_guard.h"

#include <atomic>
#include <mutex>
#include <string>
#include <unordered_map>

namespace meshpipe::python {

namespace {

struct State {
  int readers = 0;
  bool writer = false;
  const char* what = "";  // the operation named in refusals
};

// Calls check it without the GIL (accessors of a ChunkedMesh release it), hence the mutex;
// the count lets the common case (nothing running) skip the lock.
std::mutex g_mutex;
std::unordered_map<const void*, State> g_uses;
std::atomic<int> g_count{0};

[[noreturn]] void refuse(const char* what, const State& s) {
  throw Busy(std::string(what) + ": the mesh is in use by " + s.what +
             (s.writer ? ", which is changing it" : "") +
             " (a call from inside its callback, or from another thread): call it when " + s.what +
             " has returned");
}

}  // namespace

MeshUse::MeshUse(const void* mesh, const char* what, Use use) : mesh_(mesh), use_(use) {
  if (!mesh_) return;
  std::lock_guard<std::mutex> lock(g_mutex);
  auto it = g_uses.find(mesh_);
  if (it != g_uses.end()) {
    const State& s = it->second;
    if (s.writer || (use == Use::Write && s.readers > 0)) refuse(what, s);
  }
  State& s = g_uses[mesh_];
  if (!s.writer && s.readers == 0) s.what = what;  // name the outermost operation
  if (use == Use::Write)
    s.writer = true;
  else
    ++s.readers;
  ++g_count;
}

MeshUse::~MeshUse() {
  if (!mesh_) return;
  std::lock_guard<std::mutex> lock(g_mutex);
  auto it = g_uses.find(mesh_);
  if (it == g_uses.end()) return;
  State& s = it->second;
  if (use_ == Use::Write)
    s.writer = false;
  else
    --s.readers;
  if (!s.writer && s.readers == 0) g_uses.erase(it);
  --g_count;
}

void check_idle(const void* mesh, const char* what, bool write) {
  if (g_count.load(std::memory_order_relaxed) == 0) return;
  std::lock_guard<std::mutex> lock(g_mutex);
  auto it = g_uses.find(mesh);
  if (it == g_uses.end()) return;
  if (it->second.writer || write) refuse(what, it->second);
}

namespace {
/// What a view's capsule holds: the array, counted as exported until the capsule goes.
struct Export {
  explicit Export(std::shared_ptr<const BasePropertyArray> a) : array(std::move(a)) {
    array->add_export(1);
  }
  ~Export() { array->add_export(-1); }
  std::shared_ptr<const BasePropertyArray> array;
};
}  // namespace

py::array export_view(std::shared_ptr<const BasePropertyArray> array, const py::dtype& dtype,
                      std::vector<py::ssize_t> shape, std::vector<py::ssize_t> strides,
                      const void* data, bool writeable) {
  auto* keep = new Export(std::move(array));
  py::capsule base(keep, [](void* p) { delete static_cast<Export*>(p); });
  py::array a(dtype, std::move(shape), std::move(strides), data, base);
  if (!writeable)
    py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return a;
}

void check_no_views(const HalfedgeMesh& m, const char* what) {
  std::string names;
  for (const PropertyContainer* c :
       {&m.vertex_property_container(), &m.halfedge_property_container(),
        &m.edge_property_container(), &m.face_property_container()})
    for (const auto& a : c->arrays())
      if (a->exports() > 0) {
        if (!names.empty()) names += ", ";
        names += a->name() == "mp:point" ? std::string("points()") : "'" + a->name() + "'";
      }
  if (!names.empty())
    throw BufferInUse(std::string(what) + ": numpy views of the mesh's arrays exist (" + names +
                      "), and this call would resize them under the views: delete the views "
                      "(or keep copies: .copy()) first");
}

}  // namespace meshpipe::python
