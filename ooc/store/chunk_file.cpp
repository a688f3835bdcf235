// The chunk file container (layout in chunk_file.h).
//
// Formats used:
// - LZ4 block format (no frame): Y. Collet, "LZ4 Block Format Description",
//   lz4/doc/lz4_Block_format.md; produced by LZ4_compress_default and read back with
//   LZ4_decompress_safe of liblz4, which never reads or writes out of bounds on bad input.
// - xxHash64 with seed 0: Y. Collet, "xxHash fast digest algorithm", xxhash/doc/xxhash_spec.md;
//   computed with XXH64 of libxxhash.
// - Zigzag coding of signed differences as in Protocol Buffers' sint encoding
//   ((d << 1) ^ (d >> 63)); byte shuffle as in Blosc's shuffle filter. Both are reimplemented
//   here from their descriptions.
#include "ooc/store/chunk_file.h"

#include <lz4.h>
#include <xxhash.h>

#include <cstring>
#include <limits>

namespace meshpipe {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__,
              "chunk files are little-endian; a big-endian port needs byte swapping here");

namespace {

template <class T>
void put(std::vector<uint8_t>& b, T v) {
  size_t n = b.size();
  b.resize(n + sizeof(T));
  std::memcpy(b.data() + n, &v, sizeof(T));
}
void put_bytes(std::vector<uint8_t>& b, const void* p, size_t n) {
  if (n == 0) return;
  const size_t at = b.size();
  b.resize(at + n);
  std::memcpy(b.data() + at, p, n);
}
template <class T>
T get(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

std::string hex64(uint64_t v) {
  static const char* d = "0123456789abcdef";
  std::string s(16, '0');
  for (int i = 15; i >= 0; --i, v >>= 4) s[i] = d[v & 15];
  return s;
}

bool is_integer_type(SectionType t) {
  return t == SectionType::U32 || t == SectionType::U64 || t == SectionType::I32;
}

// ---- filters (in place or between buffers of equal size)

// Scalars are read and written through memcpy (no aliasing assumptions about the buffer).
template <class U>
void delta_encode(uint8_t* p, size_t n) {
  using S = std::make_signed_t<U>;
  U prev = 0;
  for (size_t i = 0; i < n; ++i) {
    U x;
    std::memcpy(&x, p + i * sizeof(U), sizeof(U));
    U d = static_cast<U>(x - prev);
    prev = x;
    U z = static_cast<U>((d << 1) ^ static_cast<U>(static_cast<S>(d) >> (sizeof(U) * 8 - 1)));
    std::memcpy(p + i * sizeof(U), &z, sizeof(U));
  }
}
template <class U>
void delta_decode(uint8_t* p, size_t n) {
  U prev = 0;
  for (size_t i = 0; i < n; ++i) {
    U z;
    std::memcpy(&z, p + i * sizeof(U), sizeof(U));
    U d = static_cast<U>((z >> 1) ^ static_cast<U>(0 - (z & 1)));
    prev = static_cast<U>(prev + d);
    std::memcpy(p + i * sizeof(U), &prev, sizeof(U));
  }
}
void delta(uint8_t* p, size_t bytes, size_t scalar, bool encode) {
  if (scalar == 4)
    encode ? delta_encode<uint32_t>(p, bytes / 4) : delta_decode<uint32_t>(p, bytes / 4);
  else if (scalar == 8)
    encode ? delta_encode<uint64_t>(p, bytes / 8) : delta_decode<uint64_t>(p, bytes / 8);
}
void shuffle(const uint8_t* in, uint8_t* out, size_t bytes, size_t scalar) {
  const size_t n = bytes / scalar;
  for (size_t b = 0; b < scalar; ++b) {
    uint8_t* o = out + b * n;
    const uint8_t* i = in + b;
    for (size_t k = 0; k < n; ++k) o[k] = i[k * scalar];
  }
}
void unshuffle(const uint8_t* in, uint8_t* out, size_t bytes, size_t scalar) {
  const size_t n = bytes / scalar;
  for (size_t b = 0; b < scalar; ++b) {
    const uint8_t* i = in + b * n;
    uint8_t* o = out + b;
    for (size_t k = 0; k < n; ++k) o[k * scalar] = i[k];
  }
}

}  // namespace

uint64_t xxhash64(const void* data, size_t n) {
  return XXH64(data, n, 0);
}

size_t section_type_size(SectionType t) {
  switch (t) {
    case SectionType::Bytes:
      return 1;
    case SectionType::U32:
    case SectionType::I32:
    case SectionType::F32:
      return 4;
    case SectionType::U64:
    case SectionType::F64:
      return 8;
  }
  return 0;
}

// ------------------------------------------------------------------ writer

ChunkFileWriter::ChunkFileWriter(uint32_t chunk_id) {
  put_bytes(buf_, kChunkMagic, 8);
  put<uint32_t>(buf_, kChunkFormatVersion);
  put<uint32_t>(buf_, chunk_id);
  put<uint64_t>(buf_, xxhash64(buf_.data(), 16));
}

void ChunkFileWriter::add(const std::string& name, SectionType type, uint8_t components,
                          const void* data, uint64_t count, uint8_t filter,
                          const std::string& aux) {
  if (name.empty() || name.size() > 65535)
    throw InvalidArgument("chunk file: bad section name '" + name + "'");
  if (aux.size() > 65535) throw InvalidArgument("chunk file: aux data of '" + name + "' too big");
  if (components == 0) throw InvalidArgument("chunk file: section '" + name + "' has 0 components");
  for (auto& s : sections_)
    if (s.name == name) throw InvalidArgument("chunk file: duplicate section '" + name + "'");
  const size_t scalar = section_type_size(type);
  if (scalar == 0) throw InvalidArgument("chunk file: bad type of section '" + name + "'");
  const uint64_t max_count = std::numeric_limits<uint64_t>::max() / (scalar * components);
  if (count > max_count) throw InvalidArgument("chunk file: section '" + name + "' too big");

  SectionInfo s;
  s.name = name;
  s.type = type;
  s.components = components;
  s.count = count;
  s.aux = aux;
  s.raw_size = count * components * scalar;
  if (!is_integer_type(type)) filter &= ~kFilterDelta;
  if (scalar == 1) filter &= ~kFilterShuffle;
  if (s.raw_size == 0) filter = kFilterNone;
  s.filter = filter;
  s.offset = buf_.size();

  const uint8_t* src = static_cast<const uint8_t*>(data);
  const size_t n = s.raw_size;
  std::vector<uint8_t> shuffled;
  if (filter & kFilterDelta) {
    scratch_.assign(src, src + n);
    delta(scratch_.data(), n, scalar, true);
    src = scratch_.data();
  }
  if (filter & kFilterShuffle) {
    shuffled.resize(n);
    shuffle(src, shuffled.data(), n, scalar);
    src = shuffled.data();
  }

  s.codec = SectionCodec::Raw;
  s.stored_size = n;
  if (n > 0 && n <= static_cast<size_t>(LZ4_MAX_INPUT_SIZE)) {
    const int bound = LZ4_compressBound(static_cast<int>(n));
    buf_.resize(s.offset + bound);
    int c = LZ4_compress_default(reinterpret_cast<const char*>(src),
                                 reinterpret_cast<char*>(buf_.data() + s.offset),
                                 static_cast<int>(n), bound);
    if (c > 0 && static_cast<size_t>(c) < n) {
      s.codec = SectionCodec::Lz4;
      s.stored_size = static_cast<uint64_t>(c);
    }
  }
  if (s.codec == SectionCodec::Raw) {
    buf_.resize(s.offset);
    put_bytes(buf_, src, n);
  } else {
    buf_.resize(s.offset + s.stored_size);
  }
  s.checksum = xxhash64(buf_.data() + s.offset, s.stored_size);
  raw_bytes_ += s.raw_size;
  sections_.push_back(std::move(s));
}

std::vector<uint8_t> ChunkFileWriter::finish() {
  const uint64_t dir_offset = buf_.size();
  put<uint32_t>(buf_, static_cast<uint32_t>(sections_.size()));
  for (auto& s : sections_) {
    put<uint16_t>(buf_, static_cast<uint16_t>(s.name.size()));
    put_bytes(buf_, s.name.data(), s.name.size());
    put<uint8_t>(buf_, static_cast<uint8_t>(s.type));
    put<uint8_t>(buf_, s.components);
    put<uint8_t>(buf_, s.filter);
    put<uint8_t>(buf_, static_cast<uint8_t>(s.codec));
    put<uint64_t>(buf_, s.count);
    put<uint64_t>(buf_, s.offset);
    put<uint64_t>(buf_, s.raw_size);
    put<uint64_t>(buf_, s.stored_size);
    put<uint64_t>(buf_, s.checksum);
    put<uint16_t>(buf_, static_cast<uint16_t>(s.aux.size()));
    put_bytes(buf_, s.aux.data(), s.aux.size());
  }
  const uint64_t dir_size = buf_.size() - dir_offset;
  const size_t footer = buf_.size();
  put<uint64_t>(buf_, dir_offset);
  put<uint64_t>(buf_, dir_size);
  put<uint64_t>(buf_, xxhash64(buf_.data() + dir_offset, dir_size));
  put<uint64_t>(buf_, xxhash64(buf_.data() + footer, 24));
  put_bytes(buf_, kChunkEndMagic, 8);
  sections_.clear();
  return std::move(buf_);
}

// ------------------------------------------------------------------ reader

void ChunkFileReader::fail(const std::string& section, const std::string& what) const {
  throw CorruptError(file_, chunk_, section, what);
}

ChunkFileReader::ChunkFileReader(std::vector<uint8_t> bytes, std::string file, uint32_t chunk_id)
    : bytes_(std::move(bytes)), file_(std::move(file)), chunk_(chunk_id) {
  const size_t size = bytes_.size();
  const uint8_t* p = bytes_.data();
  if (size < kChunkHeaderBytes + kChunkFooterBytes)
    fail("footer", "file is truncated: only " + std::to_string(size) + " bytes");

  // Header.
  if (std::memcmp(p, kChunkMagic, 8) != 0) fail("header", "not a MeshPipe chunk file (bad magic)");
  if (get<uint64_t>(p + 16) != xxhash64(p, 16)) fail("header", "checksum mismatch");
  version_ = get<uint32_t>(p + 8);
  if (version_ > kChunkFormatVersion)
    fail("header", "chunk file format version " + std::to_string(version_) +
                       " is newer than this MeshPipe (reads up to " +
                       std::to_string(kChunkFormatVersion) + "); upgrade MeshPipe");
  if (version_ == 0) fail("header", "bad format version 0");
  const uint32_t id = get<uint32_t>(p + 12);
  if (id != chunk_id)
    fail("header",
         "file holds chunk " + std::to_string(id) + ", expected chunk " + std::to_string(chunk_id));

  // Footer.
  const uint8_t* f = p + size - kChunkFooterBytes;
  if (std::memcmp(f + 32, kChunkEndMagic, 8) != 0)
    fail("footer", "no end marker: the file is truncated or its footer is damaged (" +
                       std::to_string(size) + " bytes)");
  if (get<uint64_t>(f + 24) != xxhash64(f, 24)) fail("footer", "checksum mismatch");
  const uint64_t dir_offset = get<uint64_t>(f), dir_size = get<uint64_t>(f + 8);
  if (dir_offset < kChunkHeaderBytes || dir_size < 4 || dir_offset > size - kChunkFooterBytes ||
      dir_size != size - kChunkFooterBytes - dir_offset)
    fail("footer", "directory position does not fit the file size " + std::to_string(size) +
                       " (truncated or extended file)");

  // Directory.
  const uint8_t* d = p + dir_offset;
  if (get<uint64_t>(f + 16) != xxhash64(d, dir_size)) fail("directory", "checksum mismatch");
  const uint8_t* end = d + dir_size;
  auto need = [&](size_t n) {
    if (static_cast<size_t>(end - d) < n) fail("directory", "entry runs past its end");
  };
  need(4);
  const uint32_t n_sections = get<uint32_t>(d);
  d += 4;
  uint64_t expect_offset = kChunkHeaderBytes;
  for (uint32_t i = 0; i < n_sections; ++i) {
    SectionInfo s;
    need(2);
    const uint16_t nl = get<uint16_t>(d);
    d += 2;
    need(nl + 4 + 40 + 2);
    s.name.assign(reinterpret_cast<const char*>(d), nl);
    d += nl;
    s.type = static_cast<SectionType>(d[0]);
    s.components = d[1];
    s.filter = d[2];
    s.codec = static_cast<SectionCodec>(d[3]);
    d += 4;
    s.count = get<uint64_t>(d);
    s.offset = get<uint64_t>(d + 8);
    s.raw_size = get<uint64_t>(d + 16);
    s.stored_size = get<uint64_t>(d + 24);
    s.checksum = get<uint64_t>(d + 32);
    d += 40;
    const uint16_t al = get<uint16_t>(d);
    d += 2;
    need(al);
    s.aux.assign(reinterpret_cast<const char*>(d), al);
    d += al;
    const std::string who = "entry of section '" + s.name + "'";
    const size_t scalar = section_type_size(s.type);
    if (scalar == 0 || s.components == 0) fail("directory", who + " has a bad type");
    if (s.codec != SectionCodec::Raw && s.codec != SectionCodec::Lz4)
      fail("directory", who + " has an unknown codec");
    if ((s.filter & ~(kFilterDelta | kFilterShuffle)) != 0)
      fail("directory", who + " has an unknown filter");
    if (s.count > std::numeric_limits<uint64_t>::max() / (scalar * s.components) ||
        s.raw_size != s.count * s.components * scalar)
      fail("directory", who + " has a size that does not match its element count");
    if (s.codec == SectionCodec::Raw && s.stored_size != s.raw_size)
      fail("directory", who + " stored size differs from raw size");
    // LZ4 expands at most ~255:1; a larger claim would only make us allocate a huge buffer.
    if (s.codec == SectionCodec::Lz4 && s.raw_size / 256 > s.stored_size + 1)
      fail("directory", who + " claims an impossible compression ratio");
    if (s.offset != expect_offset || s.stored_size > dir_offset - s.offset)
      fail("directory", who + " lies outside the data area");
    expect_offset = s.offset + s.stored_size;
    sections_.push_back(std::move(s));
  }
  if (d != end) fail("directory", "trailing bytes after the last entry");
  if (expect_offset != dir_offset) fail("directory", "sections do not fill the data area");
}

const SectionInfo* ChunkFileReader::find(const std::string& name) const {
  for (auto& s : sections_)
    if (s.name == name) return &s;
  return nullptr;
}

const SectionInfo& ChunkFileReader::require(const std::string& name, SectionType type,
                                            uint8_t components, uint64_t count,
                                            size_t elem_size) const {
  const SectionInfo* s = find(name);
  if (!s) fail(name, "section is missing");
  if (s->type != type || s->components != components) fail(name, "section has an unexpected type");
  if (count != UINT64_MAX && s->count != count)
    fail(name, "section has " + std::to_string(s->count) + " elements, expected " +
                   std::to_string(count));
  if (elem_size && elem_size != section_type_size(type) * components)
    fail(name, "element size mismatch");
  return *s;
}

std::vector<uint8_t> ChunkFileReader::read(const SectionInfo& s) const {
  std::vector<uint8_t> out(s.raw_size);
  read_into(s, out.data());
  return out;
}

void ChunkFileReader::check(const SectionInfo& s) const {
  const uint64_t sum = xxhash64(bytes_.data() + s.offset, s.stored_size);
  if (sum != s.checksum)
    fail(s.name, "checksum mismatch: the section is corrupt (xxHash64 " + hex64(sum) +
                     ", directory says " + hex64(s.checksum) + ")");
}

void ChunkFileReader::read_into(const SectionInfo& s, void* out_ptr) const {
  const uint8_t* src = bytes_.data() + s.offset;
  uint8_t* out = static_cast<uint8_t*>(out_ptr);
  check(s);
  const size_t n = s.raw_size;
  const size_t scalar = section_type_size(s.type);
  std::vector<uint8_t> tmp;
  uint8_t* dst = out;
  if (s.filter & kFilterShuffle) {
    tmp.resize(n);
    dst = tmp.data();
  }
  if (s.codec == SectionCodec::Lz4) {
    if (n > static_cast<size_t>(LZ4_MAX_INPUT_SIZE) ||
        s.stored_size > static_cast<uint64_t>(std::numeric_limits<int>::max()))
      fail(s.name, "compressed section too big");
    int r = LZ4_decompress_safe(reinterpret_cast<const char*>(src), reinterpret_cast<char*>(dst),
                                static_cast<int>(s.stored_size), static_cast<int>(n));
    if (r < 0 || static_cast<size_t>(r) != n)
      fail(s.name, "LZ4 data does not decompress to " + std::to_string(n) + " bytes");
  } else if (n) {
    std::memcpy(dst, src, n);
  }
  if (n == 0) return;  // (nothing to unfilter, and the buffers may be null)
  if (s.filter & kFilterShuffle) unshuffle(tmp.data(), out, n, scalar);
  if (s.filter & kFilterDelta) delta(out, n, scalar, false);
}

uint64_t ChunkFileReader::file_checksum() const {
  return xxhash64(bytes_.data(), bytes_.size());
}

}  // namespace meshpipe
