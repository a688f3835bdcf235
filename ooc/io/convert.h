// File-to-file conversion by streaming: the reader feeds the writer directly, so faces and
// vertices are kept exactly as they are (no repair) and memory stays small.
#pragma once

#include <string>
#include <vector>

#include "core/mesh_stream.h"
#include "ooc/io/mesh_io.h"

namespace meshpipe {

/// What a conversion did.
struct ConvertReport {
  uint64_t vertices = 0;  ///< vertices written
  uint64_t faces = 0;     ///< faces written
  int passes = 1;         ///< 2 when the input had to be counted first (OBJ/STL into PLY)
  ReadStats read;         ///< what the reader counted (last pass)
  double seconds = 0;
};

/// Convert `in` into `out` (formats from the extensions), keeping every vertex, face and
/// corner attribute that the output format can hold. When the writer needs counts up front
/// and the input does not declare them, the input is read twice.
/// @throws FormatError / IoError as the readers and writers do
ConvertReport convert_file(const std::string& in, const std::string& out,
                           const ReadOptions& read_options = {},
                           const WriteOptions& write_options = {});

}  // namespace meshpipe
