// Wavefront OBJ reading and writing, as a mesh stream.
//
// Format reference: Wavefront Technologies, "Object Files (.obj)", Appendix B1 of the Advanced
// Visualizer manual (version 3.0 and later). Supported: the polygonal subset, i.e. `v`, `vt`,
// `vn`, `f`, `mtllib`, `usemtl`, `#` comments and `\` line continuation; every other statement
// (`g`, `o`, `s`, `l`, `p`, `vp`, free-form geometry...) is ignored and counted.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/mesh_stream.h"

namespace meshpipe {

/// Read the OBJ file at `path` and stream it into `sink`.
///
/// The file is read twice: a quick first pass (no number parsing) finds what the header must
/// announce (vertex colors, corner attributes, mtllib and usemtl names, header comments), the
/// second pass parses and streams. Memory: the `vt` and `vn` tables are kept (16 and 24 bytes
/// per entry), plus one vertex batch and one face batch; vertex positions are not kept.
///
/// Stream produced:
///  - header: source = `path`; precision = Float64 always (text may carry any number of digits
///    and the precision cannot be known before parsing every coordinate; positions are
///    delivered as parsed, to the nearest double); vertex_count and
///    face_count are set when `options.lenient` is false (a strict read either delivers exactly
///    that many or throws) and left empty when it is true; metadata.source_format = "obj";
///    metadata.comments = the `#` lines before the first statement, without the `#` and one
///    following space; metadata.mtllibs = the `mtllib` file names (each listed once, in order);
///    metadata.materials = the distinct `usemtl` names in order of first use.
///  - vertex attribute "color" (3 components, Float32, normally in [0,1]) if any `v` line has
///    six numbers (`v x y z r g b`); vertices without a color get NaN. The
///    optional `w` of `v x y z w` is dropped (with a warning if it is not 1).
///  - face attribute "material" (1 component, Int32) = index into metadata.materials of the
///    `usemtl` in force, -1 before the first one; present only if the file has a `usemtl`.
///  - corner attribute "texcoord" (2 components u v, Float32) if some face corner has a `vt`
///    index, corner attribute "normal" (3 components, Float32) if some face corner has a `vn`
///    index; corners without one get NaN. The optional `w` of `vt` is dropped (with a warning
///    if it is not 0). Attribute values are rounded to float, their declared type (what
///    every consumer of colors, normals and texture coordinates uses); this is what makes a
///    write by ObjWriter and a read give them back exactly, in their shortest form.
///  - vertices and faces in file order. Batches of both kinds may interleave; a face batch only
///    refers to vertices delivered before it.
///
/// Indices may be absolute (1-based) or negative (relative to the entries defined so far).
/// On `v`, `vt`, `vn` and `f` lines a token starting with `#` begins a trailing comment.
/// Errors (FormatError; where = "line N", the first physical line of the statement):
///  - malformed number or index (the message gives the token and its column), a `v` line
///    without 3, 4 or 6 numbers, a `vn` without 3, a `vt` without 1 to 3, an index 0, `usemtl`
///    without a name: always fatal.
///  - a face index referring to an entry not defined yet (forward or out of range), a face with
///    fewer than 3 corners, a NaN or infinite vertex coordinate: fatal, unless
///    `options.lenient`, which skips the face (counted in ReadStats::skipped_faces) or the
///    vertex (ReadStats::skipped_vertices; later vertices are renumbered so that indices stay
///    dense, and faces using the vertex are skipped).
///
/// @param path     file to read
/// @param sink     receives begin, vertex and face batches, end
/// @param options  lenient, batch_size (vertices and faces per batch, >= 1) and progress (called
///                 after every batch and during the first pass with the fraction of the work
///                 done; returning false throws Cancelled); weld_stl is not used
/// @return what was read (also passed to sink.end())
/// @throws IoError if the file cannot be opened or read, FormatError as above, Cancelled,
///         InvalidArgument if options.batch_size is 0; and whatever the sink throws
ReadStats read_obj(const std::string& path, MeshSink& sink, const ReadOptions& options = {});

/// A MeshSink that writes an OBJ file.
///
/// What is written:
///  - `# ` + each of metadata.comments, then one `mtllib` line per metadata.mtllibs entry.
///  - one `v x y z` line per vertex, `v x y z r g b` when the stream has a 3-component vertex
///    attribute "color" (values as they travel in the stream, i.e. already in [0,1] for
///    integer colors read with a `normalize`; vertices whose color has a NaN get no color).
///  - positions in the shortest decimal that parses back to the same double, whatever
///    header.precision says, so that read_obj gives every position back exactly. (The float's
///    shortest decimal would be shorter for Float32 positions, but read_obj, which cannot know
///    the precision up front, would read it as a different double.)
///  - attribute values in the shortest decimal of the float when the file_type is Float32 and
///    the value is exactly a float, else in the shortest decimal of the double. read_obj rounds
///    attribute values to float, so it gives back exactly every attribute value that is a
///    float (streams from read_obj, read_stl and float PLY columns always qualify), and others
///    rounded to float.
///  - a 3-component vertex attribute "normal" becomes one `vn` line after each `v` line, and a
///    2- or 3-component vertex attribute "texcoord" one `vt` line, used by the faces'
///    corners, unless the stream has a corner attribute of the same name (which wins; the
///    vertex one is then dropped).
///  - corner attribute "texcoord" (2 or 3 components) as `vt` lines and "normal" (3
///    components) as `vn` lines, written just before the `f` lines of each face batch, with
///    exactly equal values shared within the batch (not across batches, so that memory stays
///    bounded). A corner whose value has a NaN gets no `vt`/`vn` index.
///  - faces as `f a b c`, `f a/t b/t c/t`, `f a//n ...` or `f a/t/n ...` with absolute indices.
///  - face attribute "material" (1 component) as `usemtl` lines where it changes: the name is
///    metadata.materials[m], or `material_m` when m is beyond that list; faces with a negative
///    material after a `usemtl` keep the previous material (OBJ cannot unset one).
/// Every other attribute is not written and is listed by dropped_attributes().
///
/// The sink contract is checked: a face referring to a vertex not delivered yet throws
/// InvalidArgument. Write failures throw IoError (at the latest from end()).
class ObjWriter : public MeshSink {
 public:
  /// @param path  file to create (truncated if it exists); opened in begin()
  explicit ObjWriter(const std::string& path);
  ~ObjWriter() override;
  ObjWriter(const ObjWriter&) = delete;
  ObjWriter& operator=(const ObjWriter&) = delete;

  void begin(const StreamHeader& header) override;
  void vertices(const VertexBatch& batch) override;
  void faces(const FaceBatch& batch) override;
  void end(const ReadStats& stats) override;

  /// Valid after begin(): the attributes not written, as "vertex:NAME", "face:NAME" or
  /// "corner:NAME", in metadata order.
  std::vector<std::string> dropped_attributes() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace meshpipe
