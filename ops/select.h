// Selection builders and the seam-aware basics every selection op shares, over a ChunkedMesh
// (a store of many chunks or an in-memory mesh as one chunk: same calls, same results).
//
// Invariants kept by every function here (see ooc/seam_index.h for canonical elements):
// - all copies of a seam vertex, and both copies of a chunk border edge, carry the same bit;
// - chunk border halfedges are never selected;
// - a selection's layout is the element storage sizes of the chunks it was made for; using
//   it after the connectivity changed (deletion) throws InvalidArgument.
// Counts and iteration see each element once (its canonical copy).
#pragma once

#include <functional>
#include <memory>

#include "core/selection.h"
#include "core/types.h"
#include "ooc/chunked_mesh.h"

namespace meshpipe {

/// A region of space for select_*_inside.
struct Volume {
  enum class Shape { Box, Sphere };
  Shape shape = Shape::Box;
  BBox box;              ///< Box: closed, min <= p <= max on every axis
  Vec3 center{0, 0, 0};  ///< Sphere: center
  double radius = 0;     ///< Sphere: closed ball, |p - center| <= radius
  static Volume make_box(const BBox& b) {
    Volume v;
    v.box = b;
    return v;
  }
  static Volume make_sphere(const Vec3& c, double r) {
    Volume v;
    v.shape = Shape::Sphere;
    v.center = c;
    v.radius = r;
    return v;
  }
  bool contains(const Vec3& p) const {
    if (shape == Shape::Sphere) return (p - center).squaredNorm() <= radius * radius;
    return (p.array() >= box.min.array()).all() && (p.array() <= box.max.array()).all();
  }
};

/// Throws InvalidArgument unless `sel` fits the current layout of `mesh`.
/// @param what  the calling operation, for the message
void check_selection(const SeamIndex& index, const Selection& sel, const char* what);

/// Exact number of distinct selected elements (seam copies once). O(number of chunks + seams).
uint64_t count_selected(const SeamIndex& index, const Selection& sel);

/// The selected canonical elements, by chunk then index.
std::vector<Handle> selected_handles(const SeamIndex& index, const Selection& sel);

/// How copies are made to agree.
enum class CopyRule {
  Owner,  ///< every copy takes the canonical copy's bit
  Any,    ///< every copy is set if one copy is set
};
/// Make all copies of every seam vertex / border edge agree (halfedges: clear borders).
void sync_copies(const SeamIndex& index, Selection& sel, CopyRule rule);

/// Select (value true) or deselect one element and all its copies.
/// @param h  a handle of sel.kind() inside the layout, not a chunk border halfedge (which
///           ChunkedMesh never hands out); else InvalidArgument
void set_selected(const SeamIndex& index, Selection& sel, Handle h, bool value);

/// Flip every live element (border halfedges stay clear).
void invert_selection(const SeamIndex& index, Selection& sel);

/// No element of `kind`.
Selection empty_selection(const SeamIndex& index, ElementKind kind);
/// Every element of `kind`.
Selection select_all(const SeamIndex& index, ElementKind kind);

/// Elements on the true mesh boundary (never chunk seams): boundary halfedges, edges with a
/// boundary halfedge, faces with a boundary edge, vertices on a boundary edge or isolated.
/// @param progress  fraction of chunks done; false cancels (throws Cancelled)
Selection select_boundary(const ChunkedMesh& mesh, ElementKind kind,
                          const ProgressFn& progress = {});

/// Elements for which `fn(handle)` is true, asked once per element (canonical handles), chunk
/// after chunk on the calling thread (fn may call back into the mesh, e.g. Python).
Selection select_by_expr(const ChunkedMesh& mesh, ElementKind kind,
                         const std::function<bool(Handle)>& fn, const ProgressFn& progress = {});

/// A per-chunk predicate: fills `mask` (one byte per element of the chunk's storage, zeroed
/// on entry) with nonzero for the elements to select. Masks at non-canonical copies are
/// ignored: copies take their canonical copy's value.
using ChunkPredicate = std::function<void(const Chunk& chunk, uint8_t* mask)>;
/// Elements chosen by `fn` for whole chunks at a time.
/// @param parallel  run chunks in parallel (fn must be thread-safe); false: one after the
///                  other on the calling thread
Selection select_where(const ChunkedMesh& mesh, ElementKind kind, const ChunkPredicate& fn,
                       bool parallel, const ProgressFn& progress = {});

/// Elements inside `volume`: a vertex if its position is; any other element if all its
/// vertices are.
Selection select_inside(const ChunkedMesh& mesh, ElementKind kind, const Volume& volume,
                        const ProgressFn& progress = {});

/// A selection as the bytes of a selection file: "MPSL", u8 element kind, then
/// ChunkedBitset::serialize().
std::vector<uint8_t> selection_to_bytes(const Selection& sel);
/// Parse selection_to_bytes() output. @param source  names the bytes in errors
/// @throws FormatError naming `source` on bad or truncated bytes
Selection selection_from_bytes(const std::vector<uint8_t>& bytes, const std::string& source);

namespace detail {
/// Fill `out` chunk by chunk: fn(chunk, mask) with mask zeroed, sized to the chunk's storage of
/// out.kind(); non-canonical entries are then cleared and copies synced with `rule`.
void fill_selection(const ChunkedMesh& mesh, const SeamIndex& index, Selection& out,
                    const std::function<void(const Chunk&, std::vector<uint8_t>&)>& fn,
                    bool parallel, CopyRule rule, const ProgressFn& progress);
/// Size of kind `k` in a chunk mesh's storage.
size_t storage_size(const HalfedgeMesh& m, ElementKind k);
/// Calls fn(local index) for every live element of kind `k` of a chunk mesh, in index order.
template <class Fn>
void for_each_live(const HalfedgeMesh& m, ElementKind k, Fn&& fn) {
  switch (k) {
    case ElementKind::Vertex:
      for (Vertex v : m.vertices()) fn(v.idx());
      break;
    case ElementKind::Halfedge:
      for (Halfedge h : m.halfedges()) fn(h.idx());
      break;
    case ElementKind::Edge:
      for (Edge e : m.edges()) fn(e.idx());
      break;
    case ElementKind::Face:
      for (Face f : m.faces()) fn(f.idx());
      break;
  }
}
}  // namespace detail

}  // namespace meshpipe
