// Bridges between mesh streams and HalfedgeMesh: MeshBuilder turns a stream into a mesh
// (with the non-manifold repair of HalfedgeMesh::build_from_polygons), emit_mesh() turns a
// mesh back into a stream for writers.
//
// Attribute <-> property mapping (both directions):
//   vertex attributes  -> vertex properties named AttributeSpec::name
//   face attributes    -> face properties
//   corner attributes  -> halfedge properties; the corner value of vertex i of face f lives on
//                         the halfedge of f whose to_vertex is that vertex.
//   1 component: int property for integer file types (UInt32 keeps its bit pattern in int32),
//   float for Float32, double for Float64; 2, 3, 4 components: Vec2, Vec3, Vec4 properties.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "core/halfedge_mesh.h"
#include "core/mesh_stream.h"

namespace meshpipe {

/// A MeshSink that builds a HalfedgeMesh. Vertices go straight into the mesh; faces are
/// buffered as an index soup and built in end().
class MeshBuilder : public MeshSink {
 public:
  /// @param mesh  an empty mesh to fill (kept by reference; must outlive the builder)
  explicit MeshBuilder(HalfedgeMesh& mesh);
  ~MeshBuilder() override;
  void begin(const StreamHeader& header) override;
  void vertices(const VertexBatch& batch) override;
  void faces(const FaceBatch& batch) override;
  void end(const ReadStats& stats) override;

  /// Vertices (by stream index) never to split even if their faces form several fans (see
  /// HalfedgeMesh::build_from_polygons). Call before end().
  void set_keep_fans(std::vector<uint8_t> flags) { keep_fans_ = std::move(flags); }

  /// Valid after end(): what the build counted and repaired.
  const BuildReport& report() const { return report_; }
  /// Valid after end(): what the reader counted.
  const ReadStats& read_stats() const { return read_stats_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  HalfedgeMesh& mesh_;
  std::vector<uint8_t> keep_fans_;
  BuildReport report_;
  ReadStats read_stats_;
};

/// Options of emit_mesh().
struct EmitOptions {
  size_t batch_size = 1 << 16;  ///< elements per batch
  /// Also emit user properties not listed in the mesh's metadata layouts (new ones get a
  /// Float32 file type, or Int32 for int properties, and the property name as column name).
  bool include_new_properties = true;
  /// Emit halfedge properties as corner attributes (OBJ texcoords/normals per corner).
  bool include_corner_attributes = true;
  std::string source;  ///< name for messages
};

/// Stream `mesh` into `sink`: header (exact counts; metadata with the attribute layouts actually
/// emitted), vertices in index order (deleted ones skipped, indices compacted), faces.
/// Attributes come from the mesh's metadata layouts first (file order, file types and column
/// names kept), then from other user properties.
void emit_mesh(const HalfedgeMesh& mesh, MeshSink& sink, const EmitOptions& options = {});

/// The attribute layouts emit_mesh() uses for `mesh`: its metadata layouts whose property
/// exists, then (with include_new_properties) the other user properties.
struct EmitLayout {
  std::vector<AttributeSpec> vertex, face, corner;
};
EmitLayout emit_layout(const HalfedgeMesh& mesh, const EmitOptions& options = {});

/// Values of the property named spec.name in `c` for elements `ids` (spec.components doubles
/// each, written to `out`). Missing property: NaN values.
void load_attribute(const PropertyContainer& c, const AttributeSpec& spec, const uint32_t* ids,
                    size_t n, double* out);

}  // namespace meshpipe
