// The streaming interface between file readers, mesh builders, writers and (later) the
// out-of-core importer. A reader pushes a header, then batches of vertices and faces, then
// end(); a sink consumes them without ever needing the whole mesh at once.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "core/types.h"

namespace meshpipe {

/// Scalar types a file column can have (PLY's set, which covers OBJ and STL).
enum class ScalarType : uint8_t { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };

/// Size in bytes of one value of `t`.
size_t scalar_size(ScalarType t);
/// True for the integer types.
bool is_integer(ScalarType t);
/// PLY spelling of `t` ("char", "uchar", ..., "double").
const char* scalar_name(ScalarType t);

/// One attribute carried per vertex, per face or per face corner.
///
/// Values travel as doubles (exact for every ScalarType). The mesh stores an attribute as a
/// property named `name`: 1 component -> int (integer file types) / float (Float32) / double
/// (Float64) property, 2..4 components -> Vec2/Vec3/Vec4 property.
struct AttributeSpec {
  std::string name;    ///< mesh property name: "normal", "color", "quality"...
  int components = 1;  ///< 1..4
  ScalarType file_type = ScalarType::Float32;  ///< type in the file, to write it back exactly
  std::vector<std::string> file_names;         ///< the file's column names, one per component
  /// For colors stored as integers: values are divided by this on read (255 for uchar) so the
  /// property holds [0,1], and multiplied back on write. 0 = values kept as they are.
  double normalize = 0.0;
};

/// Everything a file carries that is not geometry, kept so that a writer can reproduce it.
struct FileMetadata {
  std::vector<std::string> comments;   ///< PLY `comment` lines, OBJ `#` header comments
  std::vector<std::string> obj_info;   ///< PLY `obj_info` lines
  std::vector<std::string> mtllibs;    ///< OBJ `mtllib` file names
  std::vector<std::string> materials;  ///< OBJ `usemtl` names, indexed by face property "material"
  std::string stl_header;              ///< binary STL 80-byte header / ascii `solid` name
  std::string source_format;           ///< "ply-binary-le", "ply-binary-be", "ply-ascii", "obj",
                                       ///< "stl-binary", "stl-ascii"
  ScalarType face_count_type = ScalarType::UInt8;  ///< PLY list count type of faces
  ScalarType face_index_type = ScalarType::Int32;  ///< PLY list index type of faces
  std::vector<AttributeSpec> vertex_attributes;    ///< in file order
  std::vector<AttributeSpec> face_attributes;      ///< in file order
  std::vector<AttributeSpec> corner_attributes;    ///< per face corner (OBJ vt/vn)
};

/// Up-front description of a stream.
struct StreamHeader {
  std::string source;                        ///< file name, for messages
  std::optional<uint64_t> vertex_count;      ///< known before reading (PLY, binary STL)
  std::optional<uint64_t> face_count;        ///< known before reading (PLY, binary STL)
  Precision precision = Precision::Float32;  ///< precision of positions in the source
  FileMetadata metadata;
};

/// A batch of consecutive vertices. Vertex i of the batch has global index `first + i`.
struct VertexBatch {
  uint64_t first = 0;
  size_t count = 0;
  const double* positions = nullptr;  ///< 3*count values, xyz interleaved
  /// One pointer per header.metadata.vertex_attributes entry: components*count values,
  /// interleaved per vertex.
  std::vector<const double*> attributes;
};

/// A batch of consecutive polygon faces. Face i uses indices[offsets[i] .. offsets[i+1]),
/// which are 0-based global vertex indices, already resolved (no negative OBJ indices).
struct FaceBatch {
  uint64_t first = 0;
  size_t count = 0;
  const uint64_t* offsets = nullptr;  ///< count+1 values, offsets[0] == 0
  const uint64_t* indices = nullptr;  ///< offsets[count] values
  /// One pointer per metadata.face_attributes entry: components*count values.
  std::vector<const double*> attributes;
  /// One pointer per metadata.corner_attributes entry: components*offsets[count] values.
  std::vector<const double*> corner_attributes;
};

/// What a reader counted while reading.
struct ReadStats {
  uint64_t vertices = 0;              ///< vertices handed out
  uint64_t faces = 0;                 ///< faces handed out (after tristrip expansion)
  uint64_t skipped_faces = 0;         ///< bad faces skipped under `lenient`
  uint64_t skipped_vertices = 0;      ///< vertices with NaN/Inf coordinates under `lenient`
  uint64_t ignored_lines = 0;         ///< OBJ statements not understood, ignored
  uint64_t skipped_elements = 0;      ///< PLY elements of unknown kind skipped
  uint64_t tristrips = 0;             ///< PLY tristrip lists expanded into triangles
  uint64_t bytes = 0;                 ///< bytes read
  std::vector<std::string> warnings;  ///< one line each, for the report
};

/// Consumer of a mesh stream. Calls come in the order begin, vertices*, faces*, end; all vertex
/// batches come before face batches except for OBJ, where they may interleave (faces only refer
/// to vertices already delivered).
class MeshSink {
 public:
  virtual ~MeshSink() = default;
  virtual void begin(const StreamHeader& header) = 0;
  virtual void vertices(const VertexBatch& batch) = 0;
  virtual void faces(const FaceBatch& batch) = 0;
  virtual void end(const ReadStats& stats) = 0;
};

/// Progress callback of long operations: gets the fraction done in [0,1]; returns false to
/// cancel (the operation then throws meshpipe::Cancelled after cleaning up).
using ProgressFn = std::function<bool(double)>;

/// Options shared by all readers.
struct ReadOptions {
  /// Skip bad faces (out-of-range index, NaN/Inf vertex) and count them instead of failing.
  bool lenient = false;
  /// Elements per batch handed to the sink.
  size_t batch_size = 1 << 16;
  /// STL only: merge vertices with bit-identical positions (STL stores each triangle apart).
  bool weld_stl = true;
  ProgressFn progress;  ///< may be empty
};

}  // namespace meshpipe
