// Mesh simplification by quadric-error edge collapse, on an in-memory mesh or on a chunked mesh
// of any size (chunks in parallel, seams locked within a pass, neighbouring chunks regrouped
// in later passes so that former seams are simplified too).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/halfedge_mesh.h"
#include "core/mesh_stream.h"
#include "core/selection.h"

namespace meshpipe {

class ChunkedMesh;

/// How a collapse is costed and where its vertex is placed.
enum class SimplifyCost {
  /// Lindstrom-Turk's memoryless volume cost on the current faces (the volume each face
  /// sweeps), with a small share of the Garland-Heckbert quadric of the input faces to keep
  /// it from drifting: the lowest mean distance (bench_simplify compares the two).
  kVolume,
  /// Garland-Heckbert quadrics of the input faces alone: some 30% faster.
  kQuadric,
};

/// The cost called `name`: "volume" or "quadric" (the CLI's --cost, Python's cost=).
/// @throws InvalidArgument naming the choices for any other name
SimplifyCost parse_simplify_cost(const std::string& name);

/// Options of simplify(). The target is the first of n_faces, n_vertices, ratio that is set;
/// with none set, half the faces. Every guard is off at 0 (the paper's defaults).
struct SimplifyOptions {
  uint64_t n_faces = 0;     ///< target number of faces (the result's are triangles)
  uint64_t n_vertices = 0;  ///< target number of vertices of the whole result (the paper's
                            ///< parameter); with keep_unreferenced, those no face uses
                            ///< count too (there must be fewer of them than this)
  double ratio = 0;         ///< target faces as a fraction of the input's faces as they
                            ///< are (polygons count once), in (0, 1]
  /// Keep the vertices no face uses (a scan's stray points) instead of removing them.
  bool keep_unreferenced = false;
  /// Weigh attributes in the cost (0 = off), as meshoptimizer's simplifyWithAttributes does:
  /// a collapse whose two vertices' attributes differ by d (the Euclidean distance of their
  /// values) costs as much more as a distance of attribute_weight * d, in units of the
  /// mesh's size, from the surface would; so detail in colours, normals or texture
  /// coordinates is kept where it varies. The attributes are the float, double and vector
  /// vertex properties and corner (halfedge) properties named in `attributes` (all of them
  /// if empty; int properties, such as labels, never). Placement and max_error stay
  /// geometric. Values of about 0.1-1 for colours and normals, less for coordinates that
  /// span the mesh.
  double attribute_weight = 0;
  std::vector<std::string> attributes;
  double max_error = 0;         ///< stop before a collapse whose error (a distance, see result)
                                ///< exceeds this; 0 = no limit
  double aspect_ratio = 0;      ///< reject collapses creating a triangle of aspect ratio above
                                ///< this (1 = equilateral) that is worse than before
  double edge_length = 0;       ///< reject collapses creating an edge longer than this
  unsigned max_valence = 0;     ///< reject collapses leaving a vertex of higher valence
  double normal_deviation = 0;  ///< degrees: reject collapses turning a face's normal by more
                                ///< than this from every normal it stands for (flips are
                                ///< always rejected)
  double hausdorff_error = 0;   ///< reject collapses that leave an original vertex farther
                                ///< than this from the surface
  bool lock_boundary = false;   ///< true mesh boundary vertices neither move nor go
  SimplifyCost cost = SimplifyCost::kVolume;  ///< the collapse cost (see SimplifyCost)
  /// Rounds of fitting at the end: every surviving free vertex (not locked, not on a boundary
  /// or seam) moves to the least-squares position between the input vertices it stands for
  /// (their distances along the normals of the faces they lie on) and its own quadric, so
  /// that faces straddle the input surface instead of cutting under its curvature: lower mean
  /// and largest distance for some 20% more time. 0 = the quadric placements as they are.
  /// Not done with the aspect ratio, edge length, normal deviation or Hausdorff guards (it
  /// would move vertices after they were checked).
  unsigned fit_iterations = 2;
  /// Stores only: keep every pass's chunks as a level of the store's level-of-detail
  /// hierarchy (ChunkedMesh::manifest()->lod; see LodLevel): level 0 the input, then each
  /// pass's result, the last one the store's chunks; each level's chunks point to the chunk
  /// that holds them at the next level. The levels' files cost disk, not time (links to the
  /// files the passes write anyway). Levels kept by an earlier run go (with this set or
  /// not: the run replaces the chunks they lead to); other changes leave them as they were.
  bool keep_levels = false;
  /// Fraction done; false cancels (throws Cancelled, the mesh unchanged).
  ProgressFn progress;
};

/// Figures of one pass over a chunked mesh (pass 1: every chunk with its seams locked; later
/// passes: regrouped chunks).
struct SimplifyPass {
  uint64_t chunks = 0;  ///< groups simplified in this pass
  uint64_t faces_before = 0, faces_after = 0;
  double error_limit = 0;  ///< the global error budget used by this pass
  double seconds = 0;
};

/// What simplify() did.
struct SimplifyResult {
  uint64_t faces_before = 0, faces_after = 0;
  /// The faces aimed at (from n_faces or ratio; half the faces if no target is set, and the
  /// CLI's --max-error alone aims at 1); 0 when the target is a vertex count. Above it by
  /// more than 1% means the run stopped early: at the error limit, or where no collapse the
  /// locks and guards allow was left (see target_met()).
  uint64_t target_faces = 0;
  /// The vertices aimed at (n_vertices, when it is the target; else 0), of the whole result.
  uint64_t target_vertices = 0;
  /// faces_after (or vertices_after, for a vertex target) is within 1% (and two) of the
  /// target.
  bool target_met() const {
    return target_vertices ? vertices_after <= target_vertices + target_vertices / 100 + 2
                           : faces_after <= target_faces + target_faces / 100 + 2;
  }
  uint64_t vertices_before = 0, vertices_after = 0;
  /// Vertices no face used that the run removed (0 with keep_unreferenced).
  uint64_t unreferenced_removed = 0;
  uint64_t collapses = 0;
  /// Largest error of a collapse done: the root mean square distance from the new vertex to
  /// the planes of the original faces it stands for (area weighted; boundary planes
  /// included). A `compare` of the two meshes measures the true surface distance.
  double max_error = 0;
  double seconds = 0;
  std::vector<SimplifyPass> passes;
};

/// Working memory of simplifying one chunk of a store, per face of the chunk, besides the
/// chunk in the cache: the engine, its triangle soup and the rebuilt chunk, or a curve run's
/// copy of the chunk, with room to spare over what it takes. A caller splitting a budget
/// between the chunk cache and the threads sizes the threads' part by it.
constexpr uint64_t kChunkWorkBytesPerFace = 400;

/// Simplify an in-memory mesh in place. The result is made of triangles: polygons are fanned
/// into triangles first, and targets count the faces as they were (a ratio of 0.5 of a quad
/// mesh gives as many triangles as it had quads); the result never has more faces than the
/// input. Every property survives:
///  - vertex properties of the surviving vertices (a vertex moved by a collapse keeps its own
///    values: the collapse keeps one of the edge's two vertices);
///  - face properties of the surviving faces (a fanned polygon's triangles take its values);
///  - halfedge (per-corner) properties, such as texture coordinates and corner normals: the
///    corners of a vertex with equal values form one wedge, which moves with the vertex; a
///    vertex whose corners differ (on a UV seam, a crease of corner normals) is locked, so
///    seams keep their place and their values on both sides, and no chart tears;
///  - edge properties of the edges that survive (an edge made by a collapse takes the values of
///    an edge it replaces), the fans' diagonals getting the default value.
/// Vertices no face uses are removed unless keep_unreferenced. Coordinates far from the origin (a
/// georeferenced scan) are simplified as well as at the origin (the run is relative to the
/// mesh's centre; vertices it does not move keep their coordinates bit for bit), and a mesh
/// read from doubles stays in doubles.
/// @param movable  if not null, one flag per vertex (vertices_size()): only flagged vertices
///                 may be moved or removed (the paper's `selection`); null = all may
/// @throws InvalidArgument on bad options, a movable mask of the wrong size, or a vertex of a
///         face at a non-finite position (named; the mesh is left as it was)
SimplifyResult simplify(HalfedgeMesh& mesh, const std::vector<uint8_t>* movable,
                        const SimplifyOptions& options = {});

/// Simplify a chunked mesh (a store or an in-memory mesh) in place: every chunk in parallel
/// with its seam vertices locked, the error budget shared by all chunks (a flat region gives
/// up more faces than a detailed one), then passes over groups of neighbouring chunks merged
/// into one, which simplify the former seams, until the target is met (within 1%) or a single
/// chunk is left. A store whose faces fit its cache budget as one chunk (about 1 KiB per face)
/// is merged into one chunk and simplified as one: the in-memory result. A store keeps the
/// result in its dirty chunks until commit(). Memory: the store's chunk cache plus, per
/// thread, the working set of one chunk (kChunkWorkBytesPerFace per face of the largest chunk
/// at the start; the chunk itself is in the cache): open the store with a cache budget that
/// leaves room for it. Where a regrouping makes chunks larger than that, the cache's budget
/// is lowered by what the threads' working sets grow by (to a quarter of it at least), and
/// set back when they shrink, so that the total stays what it was at the start.
/// @param movable  a VertexSelection of the mesh, or null: only its vertices may move or go
/// @throws InvalidArgument as the in-memory simplify() (a non-finite position is named with
///         its chunk; an in-memory chunked mesh is checked before any chunk changes)
SimplifyResult simplify(ChunkedMesh& mesh, const Selection* movable,
                        const SimplifyOptions& options = {});

}  // namespace meshpipe
