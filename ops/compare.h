// Metro-style surface comparison: dense sampling of each surface against the other, giving
// the symmetric (Hausdorff) maximum, mean and RMS distance, absolute and as a fraction of the
// bounding-box diagonal. Works chunk by chunk on stores.
#pragma once

#include <cstdint>
#include <string>

#include "core/mesh_stream.h"

namespace meshpipe {

class ChunkedMesh;

/// Options of compare_meshes().
struct CompareOptions {
  /// Area-uniform samples taken on each surface (every vertex is a sample too);
  /// 0 = 10 per face of the larger mesh, at most 20 million.
  uint64_t samples = 0;
  /// Also sample every edge, as Metro does, at the spacing of the area samples (at most a
  /// quarter of `samples` a surface), for the maximum only: the largest distance of a
  /// simplified surface often lies along or next to an edge (a crease, a chord under a curved
  /// input), which area samples approach slowly: with the edges and the climbs below, the
  /// largest distance no longer depends on the sample count.
  bool sample_edges = true;
  /// Climb from the largest distances found in each chunk (a local search over their faces),
  /// for the maximum only: a peak of the distance is a point, which samples approach by their
  /// spacing, and the climb converges on it.
  bool refine_max = true;
  /// Seed of the sampling (the same seed gives the same samples).
  uint64_t seed = 1;
  /// Bytes for the whole comparison: each mesh's budget is capped at half of it (all of it
  /// when both are one mesh) for the run, and that half holds its chunk cache and the
  /// distance-query structures (BVHs) of its chunks, kept least recently used first (each
  /// thread also holds the few it is querying); 0 = the smaller of the two meshes' budgets.
  uint64_t memory_budget = 0;
  /// Fraction done; false cancels (throws Cancelled).
  ProgressFn progress;
};

/// Distances from the samples of one surface to the other.
struct DistanceStats {
  uint64_t samples = 0;  ///< vertices and area samples: the mean and RMS are over these
  /// on the edges, and the climbs' queries (CompareOptions::sample_edges, refine_max): in
  /// the max only
  uint64_t edge_samples = 0;
  double max = 0, mean = 0, rms = 0;
  /// Where the largest distance was found: the point of the sampled surface (in the meshes'
  /// coordinates) farthest from the other surface; where to look first in a viewer. (0, 0, 0)
  /// if there were no samples.
  Vec3 max_at = Vec3::Zero();
};

/// What compare_meshes() measured.
struct CompareResult {
  DistanceStats a_to_b, b_to_a;
  DistanceStats symmetric;  ///< max of both maxima, mean and RMS over both sides' samples
  double diagonal = 0;      ///< of the bounding box of both meshes (the relative unit)
  double seconds = 0;
};

/// Compare two meshes (files loaded in memory or stores, any mix). Distances are exact
/// point-to-triangle distances found with Embree point queries (coordinates are taken
/// relative to the centre of the meshes' bounding box, so georeferenced scans keep their
/// precision in the float BVH).
/// @throws InvalidArgument if a mesh has no faces, or if the meshes together are less than
///         1e-12 or more than 1e12 across (where squared distances or Embree's floats would
///         underflow or overflow: scale them; anywhere from the origin is fine)
CompareResult compare_meshes(const ChunkedMesh& a, const ChunkedMesh& b,
                             const CompareOptions& options = {});

/// Metro-like text report of a comparison.
std::string to_text(const CompareResult& r);

}  // namespace meshpipe
