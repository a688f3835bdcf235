// Internal: the quadric-error edge collapse engine behind simplify(), on a plain triangle soup
// with lock flags, so that the in-memory and the chunked drivers share it. Not public API.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

#include "core/types.h"

namespace meshpipe::qem {

/// A view of the caller's input points (for the fitting): a std::vector of any allocator, or
/// none. The caller keeps them alive and unchanged until the run returns.
struct InputPoints {
  const Vec3* data = nullptr;
  size_t size = 0;
  InputPoints() = default;
  InputPoints(std::nullptr_t) {}
  template <class A>
  InputPoints(const std::vector<Vec3, A>* v)
      : data(v ? v->data() : nullptr), size(v ? v->size() : 0) {}
  explicit operator bool() const { return data != nullptr; }
};

/// Guards and limits of one run (see SimplifyOptions for their meaning).
struct Limits {
  uint64_t target_faces = 0;  ///< stop at or below this many faces
  /// If set: stop at or below this many vertices used by a triangle instead (target_faces is
  /// then not used)
  uint64_t target_vertices = 0;
  double max_error = 0;  ///< 0 = none
  double aspect_ratio = 0, edge_length = 0, normal_deviation_deg = 0, hausdorff = 0;
  unsigned max_valence = 0;
  unsigned fit_iterations = 0;  ///< rounds of fitting the free vertices to the input at the end
  bool lock_boundary = false;   ///< lock the vertices on boundary edges (found by the engine)
  bool volume_cost = false;     ///< cost and place by the memoryless volume objective (else
                                ///< by the input's quadrics alone)
  /// Per-vertex attributes weighed in the cost, `attribute_dim` floats a vertex in the
  /// caller's numbering (null or attribute_weight 0: none): a collapse whose two vertices'
  /// attributes differ by d (Euclidean) costs as much more as a distance of
  /// attribute_weight * d, in units of the mesh's size, from the faces it stands for would.
  /// The placement and the reported error stay geometric.
  const float* attributes = nullptr;
  uint32_t attribute_dim = 0;
  double attribute_weight = 0;
};

/// The error curve of a run: after each collapse, the largest error so far and the faces left.
/// Sampled at most every `curve_step` collapses (and at the end).
struct Curve {
  std::vector<double> error;
  std::vector<uint64_t> faces;
  /// Faces left if the run had stopped before the first collapse of error > e.
  uint64_t faces_at(double e, uint64_t faces_before) const;
};

/// One collapse of a run: vertex u went into v, which moved to p.
struct Step {
  Vec3 p;
  uint32_t u = 0, v = 0;
  double error = 0;  ///< the collapse's error (a double: the struct's size is the same)
};

struct Output {
  std::vector<uint8_t> vertex_alive;  ///< per input vertex
  std::vector<uint8_t> face_alive;    ///< per input triangle
  uint64_t faces = 0, collapses = 0;
  double max_error = 0;
  Curve curve;
  std::vector<Step> steps;  ///< every collapse, in an order that redoes the run (when recorded)
};

/// Simplify in place: `points` are moved, triangles rewired (a removed vertex's triangles
/// point to the vertex it collapsed into). Triangles must be consistently oriented; edges with
/// more than two triangles are treated as locked.
/// @param locked     per vertex: 1 = neither moves nor goes; 2 = the same, and the vertex is on
///                   a chunk seam: no collapse may make a triangle of three seam vertices (the
///                   neighbour chunk could make the same triangle facing the other way)
/// @param cancelled  polled now and then; true stops the run early (the caller discards it)
/// @param input      the points as they were on entry, if the caller keeps them until the run
///                   returns (the fitting reads them; else it keeps a copy); null = none
/// A mesh whose vertex numbering is far from spatial is renumbered for the run and mapped
/// back (see Renumbering in the .cpp): the results are in the caller's numbering either way.
/// If the run throws, `points` and `triangles` are left unspecified (the drivers pass copies).
Output simplify(std::vector<Vec3>& points, std::vector<std::array<uint32_t, 3>>& triangles,
                const std::vector<uint8_t>& locked, const Limits& limits, bool record_curve,
                const std::function<bool()>& cancelled = {}, InputPoints input = nullptr);

/// Redo the first collapses of a recorded run (`steps` of simplify() with record_curve) on
/// the same input it was given (points, triangles and locks as they were): up to
/// `limits.target_faces` faces (or `target_vertices` vertices), or to the first step over
/// `limits.max_error` (if set); then the fitting, as `limits` says. A run to a deep floor,
/// recorded, then redone to the target costs about one run where two runs would be needed.
/// @param input  as for simplify()
Output replay(std::vector<Vec3>& points, std::vector<std::array<uint32_t, 3>>& triangles,
              const std::vector<uint8_t>& locked, const Limits& limits,
              const std::vector<Step>& steps, InputPoints input = nullptr);

}  // namespace meshpipe::qem
