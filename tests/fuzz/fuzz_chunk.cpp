// libFuzzer harness of the chunk file reader and decoder (ooc/store/chunk_file.h,
// ooc/store/chunk_codec.h): the input is a whole chunk file. Every byte of a chunk file is under a
// checksum, so a mutated input mostly stops at the first checksum; the harness decodes the input as
// it is, then once more with every checksum recomputed (header, sections, directory, footer), which
// lets the mutations reach the directory checks, the filters, LZ4 and the chunk decoder. A decoded
// chunk must have its seam tables within the mesh, survive check_topology() and encode and decode
// back to the same file.
#include <cstring>

#include "ooc/store/chunk_codec.h"
#include "ooc/store/chunk_file.h"
#include "tests/fuzz/fuzz_util.h"

using namespace meshpipe;

namespace {

template <class T>
T get(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}
template <class T>
void put(uint8_t* p, T v) {
  std::memcpy(p, &v, sizeof(T));
}

/// Recompute the checksums of a chunk file image where its layout allows (layout in
/// ooc/store/chunk_file.h); the directory size is made to fit the file.
void fix_checksums(std::vector<uint8_t>& b) {
  const size_t size = b.size();
  if (size < kChunkHeaderBytes) return;
  put<uint64_t>(b.data() + 16, xxhash64(b.data(), 16));
  if (size < kChunkHeaderBytes + kChunkFooterBytes) return;
  uint8_t* f = b.data() + size - kChunkFooterBytes;
  const uint64_t dir_offset = get<uint64_t>(f);
  if (dir_offset < kChunkHeaderBytes || dir_offset > size - kChunkFooterBytes) return;
  const uint64_t dir_size = size - kChunkFooterBytes - dir_offset;
  put<uint64_t>(f + 8, dir_size);
  uint8_t* d = b.data() + dir_offset;
  const uint8_t* end = d + dir_size;
  if (dir_size >= 4) {
    const uint32_t n = get<uint32_t>(d);
    d += 4;
    for (uint32_t i = 0; i < n && end - d >= 2; ++i) {
      const size_t nl = get<uint16_t>(d);
      if (static_cast<size_t>(end - d) < 2 + nl + 4 + 40 + 2) break;
      d += 2 + nl + 4;
      const uint64_t offset = get<uint64_t>(d + 8), stored = get<uint64_t>(d + 24);
      if (offset <= dir_offset && stored <= dir_offset - offset)
        put<uint64_t>(d + 32, xxhash64(b.data() + offset, stored));
      d += 40;
      const size_t al = get<uint16_t>(d);
      d += 2;
      if (static_cast<size_t>(end - d) < al) break;
      d += al;
    }
  }
  put<uint64_t>(f + 16, xxhash64(b.data() + dir_offset, dir_size));
  put<uint64_t>(f + 24, xxhash64(f, 24));
}

void check_chunk(const Chunk& c) {
  const HalfedgeMesh& m = c.mesh;
  // The decoder checks the connectivity arrays as import_connectivity() does (indices in
  // range, next and prev inverse); the rest is verify_store's, which runs check_topology() on
  // whatever decodes: it must come back, whatever it finds.
  (void)m.check_topology();
  FUZZ_CHECK(c.global_ids.size() == m.vertices_size(), "global ids and vertices differ in count");
  const SeamTable& s = c.seams;
  for (uint32_t v : s.vertex_local)
    FUZZ_CHECK(v < m.vertices_size(), "seam vertex " + std::to_string(v) + " out of range");
  for (uint32_t h : s.border_halfedge)
    FUZZ_CHECK(h < m.halfedges_size(), "border halfedge " + std::to_string(h) + " out of range");
  // Whatever decodes encodes again, and the encoding is a fixed point.
  const std::vector<uint8_t> once = encode_chunk(c);
  const Chunk again = decode_chunk(once, "fuzz-again.bin", c.id);
  FUZZ_CHECK(encode_chunk(again) == once, "encode(decode(encode(chunk))) differs");
}

void decode(std::vector<uint8_t> bytes) {
  const uint32_t id = bytes.size() >= 16 ? get<uint32_t>(bytes.data() + 12) : 0;
  Chunk c;
  try {
    c = decode_chunk(std::move(bytes), "fuzz.bin", id);
  } catch (const Error&) {
    return;
  }
  check_chunk(c);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fuzz::single_thread();
  std::vector<uint8_t> bytes(data, data + size);
  decode(bytes);
  std::vector<uint8_t> fixed = bytes;
  fix_checksums(fixed);
  if (fixed != bytes) decode(std::move(fixed));
  return 0;
}
