// Connected components over a chunked mesh: a global labelling across chunks (a union-find per
// chunk, then a merge of the per-chunk components through the seam vertex groups), and the
// selections built on it: flood (whole components touched by a selection) and small
// components (the scan-cleaning step of the prototype's Listing 8).
#pragma once

#include <string>
#include <vector>

#include "ops/select.h"

namespace meshpipe {

/// Options of connected_components().
struct ComponentsOptions {
  /// If not empty, an int vertex property of this name gets each vertex's component label
  /// (every copy of a seam vertex the same); created or overwritten.
  std::string vertex_property;
  /// If not empty, an int face property of this name gets each face's component label.
  std::string face_property;
  /// Fraction done; false cancels (throws Cancelled).
  ProgressFn progress;
};

/// Components, labelled 0..n-1 in order of their smallest vertex global id (for a mesh read
/// from a file: the smallest input vertex index), so that the labels of the same mesh are the
/// same in memory and as a store of any partition.
struct ComponentsResult {
  uint64_t n_components = 0;
  std::vector<uint64_t> n_faces;                 ///< per component
  std::vector<uint64_t> n_vertices;              ///< per component (distinct vertices)
  std::vector<uint64_t> first_vertex_global_id;  ///< per component, its smallest global id
};

/// Label the connected components of `mesh` (vertices joined by edges; an isolated vertex is a
/// component of its own with no face). Writing label properties modifies the chunks (stores:
/// commit() to keep them).
ComponentsResult connected_components(ChunkedMesh& mesh, const ComponentsOptions& options = {});
/// Same, without writing properties.
ComponentsResult connected_components(const ChunkedMesh& mesh, const ProgressFn& progress = {});

/// Grow `sel` to the whole of every component it touches (a face, edge or halfedge touches the
/// components of its vertices).
void flood_selection(const ChunkedMesh& mesh, Selection& sel, const ProgressFn& progress = {});

/// The vertices of every component with fewer than `min_faces` faces or fewer than
/// `min_vertices` vertices (0 turns that test off). Deleting the selection removes those
/// components, isolated vertices included.
Selection select_small_components(const ChunkedMesh& mesh, uint64_t min_faces,
                                  uint64_t min_vertices = 0, const ProgressFn& progress = {});

}  // namespace meshpipe
