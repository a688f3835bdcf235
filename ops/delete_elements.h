// Deletion of selected elements over a chunked mesh, with garbage collection of every chunk
// and the seam tables rebuilt so that the chunks still join exactly.
#pragma once

#include "ops/select.h"

namespace meshpipe {

/// Options of delete_selected().
struct DeleteOptions {
  /// Fraction done. Returning false at the first call (0.0) cancels (throws Cancelled) with
  /// nothing changed; once chunks change, the deletion runs to the end.
  ProgressFn progress;
};

/// What delete_selected() did (counts of distinct elements, seams counted once).
struct DeleteResult {
  uint64_t vertices_before = 0, faces_before = 0, edges_before = 0;
  uint64_t vertices = 0, faces = 0, edges = 0, boundary_edges = 0;  ///< after
  uint64_t chunks_changed = 0;  ///< chunks whose connectivity or seam table changed
};

/// Delete the elements of `sel`:
/// - vertices: each vertex and every face around it;
/// - edges (and halfedges: their edges): the faces of each edge;
/// - faces: the faces.
/// Edges and vertices left without any face are deleted with the faces that used them (a
/// vertex that was isolated before stays unless selected). Every chunk is then
/// garbage-collected (element handles and selections made before are invalidated), and the
/// seam tables rebuilt. A store keeps the change in its dirty chunks until commit().
/// @throws InvalidArgument if `sel` does not fit the mesh
DeleteResult delete_selected(ChunkedMesh& mesh, const Selection& sel,
                             const DeleteOptions& options = {});

}  // namespace meshpipe
