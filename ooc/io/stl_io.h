// STL (stereolithography) reading and writing, binary and ascii, as a mesh stream.
//
// Format reference: 3D Systems, Inc., "StereoLithography Interface Specification", Valencia,
// CA, 1988 (section 6.5: the ascii `solid`/`facet`/`outer loop`/`vertex` form, and the binary
// form: an 80-byte header, a little-endian uint32 triangle count, then per triangle 12
// little-endian float32 values -- normal, three vertices -- and a uint16 "attribute byte
// count").
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/mesh_stream.h"

namespace meshpipe {

/// Read the STL file at `path` and stream it into `sink`.
///
/// Binary or ascii is detected from the content, not the name: a file whose size is exactly
/// 84 + 50 * (the uint32 at byte 80) is binary, even if it starts with "solid" (many binary
/// writers do that); otherwise a file starting with "solid" followed by text (no NUL or other
/// control bytes in its first 512 bytes) is ascii; anything else is a binary file of the wrong
/// size (truncated, or with data after the last triangle).
///
/// Stream produced:
///  - header: source = `path`; precision = Float32 (STL holds floats; ascii numbers are
///    rounded to float); face_count = the triangle count of a binary file and vertex_count = 3
///    times that without welding, both only when `options.lenient` is false (a strict read
///    either delivers exactly that or throws), unknown otherwise; metadata.source_format =
///    "stl-binary" or "stl-ascii"; metadata.stl_header = the 80-byte binary header without its
///    trailing NULs, or the name after the first ascii `solid`.
///  - face attribute "normal" (3 components, Float32): the facet normal as stored (not
///    recomputed, not normalized).
///  - face attribute "stl_attribute" (1 component, UInt16): the attribute byte count of each
///    binary triangle, only if at least one is non-zero (some programs keep colors there).
///  - vertices: with `options.weld_stl`, vertices with bit-identical positions become one
///    (+0 and -0 stay apart), numbered in order of first use. The hash table this needs has
///    16-byte slots, at least 2 per distinct vertex (at most 4 once it grows); for a binary file it
///    is sized up front to 1 to 2 slots per announced triangle (16 to 32 bytes per 50-byte record)
///    and grows from there only if more than half the triangle count of distinct vertices turn up.
///    Without welding, 3 vertices per triangle. Vertices are delivered before the faces that use
///    them; vertex and face batches interleave (each face batch only refers to vertices delivered
///    before it).
///
/// Errors (FormatError; binary: where = "byte N", ascii: where = "line N"):
///  - binary: file shorter than 84 bytes, or truncated (where = the first incomplete triangle
///    record) or with bytes after the last triangle: fatal unless `options.lenient`, which
///    reads the complete triangles (the missing ones counted in ReadStats::skipped_faces) or
///    ignores the extra bytes, with a warning.
///  - ascii: a syntax error (unexpected keyword or end of file, malformed number: the message
///    gives the token and its column): always fatal; a facet without exactly 3 vertices: fatal
///    unless `options.lenient` (skipped, counted in skipped_faces); a missing final `endsolid`:
///    fatal unless `options.lenient` (a warning).
///  - a NaN or infinite vertex coordinate: fatal unless `options.lenient`, which skips the
///    triangle (skipped_faces) and counts its bad corners in skipped_vertices.
///
/// @param path     file to read
/// @param sink     receives begin, vertex and face batches, end
/// @param options  lenient, weld_stl, batch_size (vertices and faces per batch, >= 1),
///                 progress (called after every batch with the fraction done; returning false
///                 throws Cancelled)
/// @return what was read (also passed to sink.end())
/// @throws IoError if the file cannot be opened or read, FormatError as above, Cancelled,
///         InvalidArgument if options.batch_size is 0 or welding finds more than 2^32 - 2
///         distinct vertices; and whatever the sink throws
ReadStats read_stl(const std::string& path, MeshSink& sink, const ReadOptions& options = {});

/// Options of StlWriter.
struct StlWriteOptions {
  bool binary = true;  ///< binary STL (else ascii)
};

/// A MeshSink that writes an STL file.
///
/// Memory: the positions of all vertices are kept as floats (12 bytes per vertex), since faces
/// may refer to any vertex delivered before them.
///
/// What is written:
///  - binary: the 80-byte header is metadata.stl_header (cut to 80 bytes, NUL padded), or
///    "MeshPipe" if that is empty; the triangle count is patched in by end() (so the file must
///    be seekable). The attribute byte count is the face attribute "stl_attribute" if present
///    (1 component), else 0.
///  - ascii: `solid NAME` ... `endsolid NAME`, NAME being metadata.stl_header with control
///    characters replaced by spaces; numbers in the shortest scientific form that reads back to
///    the same float.
///  - positions are rounded to float. The facet normal is the face attribute "normal" (3
///    components) if present, else the unit normal of the triangle computed from the float
///    positions (0 0 0 for a degenerate triangle).
///  - a polygon with n > 3 corners is fan-triangulated into triangles (c0, c_i, c_i+1),
///    i = 1..n-2, all with the face's normal and attribute; counted by triangulated_faces().
///    Faces with fewer than 3 corners are not written; counted by skipped_faces().
/// Every other attribute is not written and is listed by dropped_attributes().
///
/// A face referring to a vertex not delivered yet throws InvalidArgument, more than 2^32 - 1
/// triangles in a binary file throw InvalidArgument, write failures IoError (at the latest from
/// end()).
class StlWriter : public MeshSink {
 public:
  /// @param path     file to create (truncated if it exists); opened in begin()
  /// @param options  binary or ascii
  explicit StlWriter(const std::string& path, const StlWriteOptions& options = {});
  ~StlWriter() override;
  StlWriter(const StlWriter&) = delete;
  StlWriter& operator=(const StlWriter&) = delete;

  void begin(const StreamHeader& header) override;
  void vertices(const VertexBatch& batch) override;
  void faces(const FaceBatch& batch) override;
  void end(const ReadStats& stats) override;

  /// Triangles written so far.
  uint64_t triangles_written() const;
  /// Faces with more than 3 corners that were fan-triangulated.
  uint64_t triangulated_faces() const;
  /// Faces with fewer than 3 corners, not written.
  uint64_t skipped_faces() const;
  /// Valid after begin(): the attributes not written, as "vertex:NAME", "face:NAME" or
  /// "corner:NAME", in metadata order.
  std::vector<std::string> dropped_attributes() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace meshpipe
