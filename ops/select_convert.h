// Conversions between selection kinds (the prototype's Listing 3) and the topology operators
// grow and shrink (Listing 7), over chunked meshes: results are the same whether the mesh is
// one in-memory chunk or a store of many chunks, seams crossed as if they were not there.
#pragma once

#include "ops/select.h"

namespace meshpipe {

/// Convert `sel` to a selection of kind `to`. An element of kind `to` is selected when at
/// least `min_count` of the `sel` elements it is made of, or touches, are selected:
/// - vertex -> edge / halfedge / face: its endpoints / corners (min_count 1..n)
/// - halfedge -> edge: its two halfedges; halfedge -> face: the face's halfedges
/// - edge -> face: the face's edges; face -> edge: the one or two faces of the edge
/// - edge -> halfedge: both halfedges of a selected edge; face -> halfedge: the face's own
///   halfedges; X -> vertex: every vertex of a selected element (min_count ignored)
/// - same kind: a copy.
/// @param min_count  at least 1 (0 is taken as 1)
/// @throws InvalidArgument if `sel` does not fit the mesh
Selection convert_selection(const ChunkedMesh& mesh, const Selection& sel, ElementKind to,
                            unsigned min_count = 1, const ProgressFn& progress = {});

/// Grow `sel` by `steps` rings: each step adds every element sharing a vertex with a selected
/// one (vertices: the neighbours along edges). Stops early once a step changes nothing, so
/// the cost is O(min(steps, rings to the fixpoint) x mesh), whatever `steps` is.
void grow_selection(const ChunkedMesh& mesh, Selection& sel, unsigned steps = 1,
                    const ProgressFn& progress = {});
/// Shrink `sel` by `steps` rings: each step removes every selected element sharing a vertex
/// with an unselected one (the complement grown by one ring); stops at the fixpoint as
/// grow_selection does.
void shrink_selection(const ChunkedMesh& mesh, Selection& sel, unsigned steps = 1,
                      const ProgressFn& progress = {});

}  // namespace meshpipe
