// Raw access to the connectivity of a HalfedgeMesh: export to and import from plain index
// arrays (used by the chunk store to encode and decode chunks).
#include <string>

#include "core/halfedge_mesh.h"

namespace meshpipe {

namespace {
constexpr uint32_t kNone = Handle::kInvalidIndex;

[[noreturn]] void bad(const char* array, size_t i, const std::string& what) {
  throw InvalidArgument("import_connectivity: " + std::string(array) + "[" + std::to_string(i) +
                        "] " + what);
}
}  // namespace

MeshConnectivity HalfedgeMesh::export_connectivity() const {
  if (has_garbage_)
    throw InvalidArgument(
        "export_connectivity: the mesh has deleted elements; collect garbage "
        "first");
  MeshConnectivity c;
  const size_t nv = vertices_size(), nh = halfedges_size(), nf = faces_size();
  c.vertex_halfedge.resize(nv);
  c.halfedge_vertex.resize(nh);
  c.halfedge_next.resize(nh);
  c.halfedge_prev.resize(nh);
  c.halfedge_face.resize(nh);
  c.face_halfedge.resize(nf);
  const VConn* vc = vconn_.vector().data();
  const HConn* hc = hconn_.vector().data();
  const FConn* fc = fconn_.vector().data();
  for (size_t i = 0; i < nv; ++i) c.vertex_halfedge[i] = vc[i].halfedge;
  for (size_t i = 0; i < nh; ++i) {
    c.halfedge_vertex[i] = hc[i].vertex;
    c.halfedge_next[i] = hc[i].next;
    c.halfedge_prev[i] = hc[i].prev;
    c.halfedge_face[i] = hc[i].face;
  }
  for (size_t i = 0; i < nf; ++i) c.face_halfedge[i] = fc[i].halfedge;
  return c;
}

void HalfedgeMesh::import_connectivity(const MeshConnectivity& c) {
  if (vertices_size() != 0 || halfedges_size() != 0 || faces_size() != 0)
    throw InvalidArgument("import_connectivity: the mesh is not empty");
  const size_t nv = c.vertex_halfedge.size(), nh = c.halfedge_vertex.size(),
               nf = c.face_halfedge.size();
  if (nh % 2 != 0) throw InvalidArgument("import_connectivity: odd number of halfedges");
  if (c.halfedge_next.size() != nh || c.halfedge_face.size() != nh ||
      (!c.halfedge_prev.empty() && c.halfedge_prev.size() != nh))
    throw InvalidArgument("import_connectivity: halfedge arrays differ in size");
  if (nv >= kNone || nh >= kNone || nf >= kNone)
    throw InvalidArgument("import_connectivity: too many elements for one chunk");

  ++edits_;
  // Check everything before touching the mesh.
  for (size_t i = 0; i < nv; ++i)
    if (c.vertex_halfedge[i] != kNone && c.vertex_halfedge[i] >= nh)
      bad("vertex_halfedge", i, "is out of range");
  for (size_t i = 0; i < nh; ++i) {
    if (c.halfedge_vertex[i] >= nv) bad("halfedge_vertex", i, "is out of range");
    if (c.halfedge_next[i] >= nh) bad("halfedge_next", i, "is out of range");
    if (c.halfedge_face[i] != kNone && c.halfedge_face[i] >= nf)
      bad("halfedge_face", i, "is out of range");
  }
  for (size_t i = 0; i < nf; ++i)
    if (c.face_halfedge[i] >= nh) bad("face_halfedge", i, "is out of range");

  std::vector<uint32_t> prev(nh, kNone);
  for (size_t i = 0; i < nh; ++i) {
    uint32_t n = c.halfedge_next[i];
    if (prev[n] != kNone) bad("halfedge_next", i, "is the next of two halfedges");
    prev[n] = static_cast<uint32_t>(i);
  }
  if (!c.halfedge_prev.empty())
    for (size_t i = 0; i < nh; ++i)
      if (c.halfedge_prev[i] != prev[i]) bad("halfedge_prev", i, "is not the inverse of next");

  vprops_.resize(nv);
  hprops_.resize(nh);
  eprops_.resize(nh / 2);
  fprops_.resize(nf);
  VConn* vc = vconn_.vector().data();
  HConn* hc = hconn_.vector().data();
  FConn* fc = fconn_.vector().data();
  for (size_t i = 0; i < nv; ++i) vc[i].halfedge = c.vertex_halfedge[i];
  for (size_t i = 0; i < nh; ++i) {
    hc[i].vertex = c.halfedge_vertex[i];
    hc[i].next = c.halfedge_next[i];
    hc[i].prev = prev[i];
    hc[i].face = c.halfedge_face[i];
  }
  for (size_t i = 0; i < nf; ++i) fc[i].halfedge = c.face_halfedge[i];
  deleted_vertices_ = deleted_edges_ = deleted_faces_ = 0;
  has_garbage_ = false;
}

}  // namespace meshpipe
