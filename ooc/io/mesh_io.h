// Reading and writing mesh files by name: the format is chosen from the extension
// (.ply, .obj, .stl, case-insensitive).
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "core/halfedge_mesh.h"
#include "core/mesh_builder.h"
#include "core/mesh_stream.h"

namespace meshpipe {

enum class FileFormat { Ply, Obj, Stl };

/// The format of `path` from its extension; throws InvalidArgument naming the file otherwise.
FileFormat format_from_path(const std::string& path);

/// Stream the file at `path` into `sink`.
/// @throws FormatError (malformed file, naming file and line/byte), IoError (cannot read)
ReadStats read_stream(const std::string& path, MeshSink& sink, const ReadOptions& options = {});

/// The header of the file at `path` (counts where the format declares them: PLY, binary STL;
/// an OBJ's are unknown), read without the body.
/// @throws as read_stream() does on a malformed header
StreamHeader read_header(const std::string& path, const ReadOptions& options = {});

/// A mesh read from a file, with what reading and building it found.
struct LoadResult {
  HalfedgeMesh mesh;
  BuildReport build;  ///< counts of the file as read, and the repairs made
  ReadStats read;     ///< what the reader counted (skipped faces, ignored lines...)
};

/// Read a whole file into an in-memory halfedge mesh (non-manifold parts split, degenerate
/// faces dropped; both reported in LoadResult::build).
LoadResult load_mesh(const std::string& path, const ReadOptions& options = {});

/// Options for writing.
struct WriteOptions {
  /// PLY only: "ascii", "binary_little_endian" or "binary_big_endian"; empty = keep the
  /// source's PLY encoding if it had one, else binary little endian.
  std::string ply_format;
  /// STL only: binary (default) or ascii.
  bool stl_binary = true;
};

/// A sink writing the file at `path` in the format of its extension. The file is written under
/// a partial name beside `path` and appears under `path` only when end() has written all of it
/// (see ooc/io/publish.h): a failed, cancelled or killed write never leaves a truncated `path`.
std::unique_ptr<MeshSink> make_writer(const std::string& path, const WriteOptions& options = {});

/// Write `mesh` to `path` (format from the extension), every attribute the format can hold.
void save_mesh(const HalfedgeMesh& mesh, const std::string& path, const WriteOptions& options = {});

}  // namespace meshpipe
