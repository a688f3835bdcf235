// PLY reader and writer on MeshPipe's streaming interface (core/mesh_stream.h).
//
// Format reference: Greg Turk, "The PLY Polygon File Format", Stanford University, 1994
// (the file format of the Stanford 3D Scanning Repository).
//
// What is understood:
//   - format ascii / binary_little_endian / binary_big_endian, version 1.0;
//   - the scalar types by both spellings: char/int8, uchar/uint8, short/int16, ushort/uint16,
//     int/int32, uint/uint32, float/float32, double/float64; list properties with any count
//     and item type;
//   - element `vertex` (scalar x, y, z required), element `face` (list `vertex_indices` or
//     `vertex_index`), element `tristrips` (list `vertex_indices`, -1 restarts a strip);
//     every other element is skipped.
//   - ascii data: one element per line, blank lines ignored, "\r\n" accepted; values of
//     integer properties may be written as 3.0 or 3e2; "nan" / "inf" are read (and then
//     rejected as coordinates unless lenient).
//
// Attribute mapping (vertex and face scalar properties alike):
//   nx ny nz                         -> "normal",   3 components
//   red green blue [alpha]           -> "color",    3 or 4 components; normalize 255 for uchar,
//   diffuse_red ... [diffuse_alpha]     65535 for ushort (values delivered in [0,1])
//   s t | u v | texture_u texture_v  -> "texcoord", 2 components
//   | texture_s texture_t
//   any other scalar property        -> an attribute of its own name, 1 component
// A group is formed only when all of its components exist with the same scalar type;
// otherwise its properties stay separate scalars. A group takes the place of its first
// component in the file order of FileMetadata::vertex_attributes / face_attributes. List
// properties other than the face index list are skipped with a warning.
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "core/mesh_stream.h"

namespace meshpipe {

/// The three encodings of a PLY file.
enum class PlyFormat { Ascii, BinaryLittleEndian, BinaryBigEndian };

/// FileMetadata::source_format spelling of `format`: "ply-ascii", "ply-binary-le" or
/// "ply-binary-be".
const char* ply_source_format(PlyFormat format);

/// The PlyFormat named by a FileMetadata::source_format string.
/// @param source_format  e.g. header.metadata.source_format
/// @return the format, or nullopt if `source_format` is not one of the three PLY spellings
std::optional<PlyFormat> ply_format_from_source(const std::string& source_format);

/// Stream a PLY file into `sink`: begin(), vertex batches, face batches, end().
///
/// The header given to the sink has `source` = `path`, the vertex and face counts the file
/// declares (face_count is left empty when the file has tristrips, whose triangle count is not
/// known before expansion; it is 0 when there is no face element), precision Float64 if
/// property x is a double and Float32 otherwise, and the metadata: comments and obj_info lines
/// in file order, source_format, the face list's count and index types, and the vertex and
/// face attribute layouts in file order.
///
/// Faces are delivered in file order (face element, then tristrip triangles, as the elements
/// come). A tristrip is expanded into triangles of alternating orientation (triangle k of a
/// strip is (v[k], v[k+1], v[k+2]) for even k and (v[k+1], v[k], v[k+2]) for odd k);
/// triangles that repeat an index are dropped; -1 (or the largest value of an unsigned index
/// type) restarts the strip. Tristrip triangles get 0 for every face attribute. Faces with
/// fewer than 3 indices are skipped, counted in stats.skipped_faces and reported in
/// stats.warnings. Elements other than vertex, face and tristrips are skipped and their
/// instances counted in stats.skipped_elements.
///
/// Only one batch of vertices or faces is held at a time (a tristrip is expanded as it is
/// read). Vertex elements must come before face and tristrips elements that have data.
///
/// @param path     the file to read
/// @param sink     receives the stream; exceptions it throws propagate unchanged
/// @param options  lenient: instead of failing, skip faces with an out-of-range index
///                 (counted in stats.skipped_faces) and vertices with a NaN/Inf coordinate
///                 (counted in stats.skipped_vertices; they are not delivered, later vertices
///                 are renumbered to close the gap, and every face using such a vertex is
///                 skipped and counted in skipped_faces). Under lenient, fewer vertices/faces
///                 than the header declares may arrive; stats.vertices/faces say how many.
///                 batch_size: at most this many vertices or faces per batch (0 is taken
///                 as 1). progress: called after every batch with the fraction of the file
///                 consumed; returning false throws Cancelled.
/// @return what was read; the same stats are passed to sink.end()
/// @throws IoError if the file cannot be opened or read
/// @throws FormatError naming the file and "line N" (header, ascii data) or "byte N" (binary
///         data: the offset of the element record at fault) for: missing `ply` magic, an
///         unknown format or version, an unknown keyword or property type, a malformed
///         element or property line, a vertex element without scalar x, y or z, a face
///         element without its index list, faces before vertices, truncated data, a value
///         that is not a number or does not fit its type, a negative or non-integer list
///         count, an out-of-range vertex index and a NaN/Inf coordinate (these two unless
///         `options.lenient`)
/// @throws Cancelled if options.progress returns false
ReadStats read_ply(const std::string& path, MeshSink& sink, const ReadOptions& options = {});

/// Options of PlyWriter.
struct PlyWriteOptions {
  /// Encoding to write. Default: header.metadata.source_format if it names a PLY format,
  /// else binary little endian.
  std::optional<PlyFormat> format;
};

/// A MeshSink that writes a PLY file.
///
/// The header written is: `ply`, `format ...`, every metadata comment, every obj_info line,
/// `element vertex N` with `x y z` (float if header.precision is Float32, else double) and
/// then the vertex attributes in metadata order (file_type and file_names of each
/// AttributeSpec; default column names when file_names is not one per component), then
/// `element face M` with `property list <face_count_type> <face_index_type> vertex_indices`
/// and the face attributes. Corner attributes are not representable in PLY and are ignored.
///
/// Values of integer file types are written as round(value * normalize) clamped to the type's
/// range when normalize > 0, else round(value) (which must fit the type; a negative value
/// for a uint column is taken as its int32 bit pattern). Float values are cast; ascii output
/// uses the shortest text that reads back to the same float or double, so reading a file
/// this writer made and writing it again with the same metadata gives identical bytes.
///
/// Data go through a large buffer; the file is complete only after end() returned.
class PlyWriter : public MeshSink {
 public:
  /// Open `path` for writing (created or truncated).
  /// @param path     the file to write
  /// @param options  see PlyWriteOptions
  /// @throws IoError if the file cannot be created
  explicit PlyWriter(const std::string& path, const PlyWriteOptions& options = {});
  /// Closes the file if end() was not reached (the file is then incomplete).
  ~PlyWriter() override;
  PlyWriter(const PlyWriter&) = delete;
  PlyWriter& operator=(const PlyWriter&) = delete;

  /// Write the PLY header.
  /// @param header  must have vertex_count and face_count (the PLY header needs them first)
  /// @throws InvalidArgument if a count is missing, begin() was already called, or a name,
  ///         comment or attribute layout cannot be written as PLY (whitespace in a name, a
  ///         newline in a comment, a duplicate column name, components outside 1..4)
  /// @throws IoError on a write failure
  void begin(const StreamHeader& header) override;
  /// Write a batch of vertices.
  /// @param batch  one attribute pointer per header.metadata.vertex_attributes entry
  /// @throws InvalidArgument if called before begin() or after faces(), with the wrong number
  ///         of attribute arrays, beyond the declared vertex count, or with an integer value
  ///         that does not fit its file type
  /// @throws IoError on a write failure (disk full...)
  void vertices(const VertexBatch& batch) override;
  /// Write a batch of faces.
  /// @param batch  one attribute pointer per header.metadata.face_attributes entry; corner
  ///               attributes are ignored
  /// The first call ends the vertices: their count is final from then on.
  /// @throws InvalidArgument if called before begin(), with the wrong number of attribute
  ///         arrays, beyond the declared face count, with a face whose size does not fit the
  ///         count type or an index that does not fit the index type or is not below the
  ///         number of vertices written
  /// @throws IoError on a write failure
  void faces(const FaceBatch& batch) override;
  /// Flush and close the file. If fewer vertices or faces came than the header declared (a
  /// lenient reader skipped some), the counts in the written header are rewritten in place,
  /// zero-padded to the declared width (`element face 0998`), so the file stays valid.
  /// @param stats  unused
  /// @throws InvalidArgument if called without begin() or twice
  /// @throws IoError if flushing, patching the counts (an unseekable file) or closing fails
  void end(const ReadStats& stats) override;

  /// The encoding being written (valid after begin()).
  PlyFormat format() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace meshpipe
