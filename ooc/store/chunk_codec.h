// Encoding a Chunk into the sections of a chunk file (chunk_file.h) and decoding it back,
// exactly.
//
// Sections of a chunk file, format 1:
//   meta                 u64[4]: precision (0 float32, 1 float64), vertices, halfedges, faces
//   positions            f32x3 when the mesh precision is float32 and every coordinate is
//                        float-exact, else f64x3; byte-shuffled
//   vertex_halfedge      u32 per vertex            } connectivity; 0xffffffff = none;
//   halfedge_to          u32 per halfedge          } delta+zigzag and byte-shuffled.
//   halfedge_next        u32 per halfedge          } prev is not stored: it is the inverse
//   halfedge_face        u32 per halfedge          } permutation of next and rebuilt on decode
//   face_halfedge        u32 per face              }
//   global_ids           u64 per vertex, delta+zigzag, byte-shuffled
//   seams.vertex_local, seams.vertex_global, seams.vertex_owner, seams.copy_offsets,
//   seams.copy_chunks, seams.border_halfedge, seams.twin_chunk, seams.twin_halfedge
//                        the SeamTable arrays, u32 (u64 for vertex_global)
//   vertex:NAME, halfedge:NAME, edge:NAME, face:NAME
//                        one per user property, in the mesh's order: int -> i32x1,
//                        float -> f32x1, double -> f64x1, Vec2/3/4 -> f64x2/3/4; the
//                        directory's aux bytes hold the property's default value
//   metadata             the mesh's FileMetadata as JSON, only when it is not the default
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "ooc/store/chunk.h"
#include "ooc/store/chunk_file.h"
#include "ooc/store/manifest.h"

namespace meshpipe {

/// Encode a chunk into a whole chunk file image.
/// @param chunk      chunk.mesh must have no garbage; chunk.global_ids one per vertex
/// @param raw_bytes  if not null, receives the sum of the sections' raw sizes
/// @throws InvalidArgument if the mesh has garbage, global_ids has the wrong size, or a user
///         property has a type the store cannot hold (PropertyType::Other)
std::vector<uint8_t> encode_chunk(const Chunk& chunk, uint64_t* raw_bytes = nullptr);

/// Decode a chunk from a checked chunk file.
/// @throws CorruptError naming the section that is missing, corrupt or inconsistent
Chunk decode_chunk(const ChunkFileReader& file);

/// Decode a chunk from a whole file image.
/// @param bytes     the file's bytes
/// @param file      file name for messages
/// @param chunk_id  the chunk expected in the file
/// @throws CorruptError naming file, chunk and section
Chunk decode_chunk(std::vector<uint8_t> bytes, const std::string& file, uint32_t chunk_id);

/// The manifest entry of a chunk: counts and bounds (the file fields are left empty).
ChunkInfo chunk_info(const Chunk& chunk);

/// Section name of a user property: "vertex:NAME", "halfedge:NAME", "edge:NAME", "face:NAME".
std::string property_section_name(ElementKind kind, const std::string& name);

}  // namespace meshpipe
