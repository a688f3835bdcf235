// The chunk file container: a self-checking file of named, typed, LZ4-compressed sections.
//
// Layout (all integers little-endian):
//
//   header    24 bytes  "MPCHUNK1", u32 format version, u32 chunk id, u64 xxHash64 of the
//                       first 16 bytes
//   sections            the stored bytes of each section, back to back (no padding)
//   directory           u32 section count, then per section: u16 name length, name, u8 scalar
//                       type, u8 components, u8 filter, u8 codec, u64 count, u64 offset,
//                       u64 raw size, u64 stored size, u64 xxHash64 of the stored bytes,
//                       u16 aux length, aux bytes
//   footer    40 bytes  u64 directory offset, u64 directory size, u64 xxHash64 of the
//                       directory, u64 xxHash64 of these 24 bytes, "MPCHEND1"
//
// Every byte of the file is covered by one checksum, so a flipped byte anywhere is found and
// named (header, a section, directory or footer); a truncated file loses its footer and is
// found at once. A section's raw bytes are `count` elements of `components` scalars; before
// compression they pass through an invertible filter (delta+zigzag of integers, byte
// shuffle) that makes them compress better.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/error.h"

namespace meshpipe {

/// Magic and version of chunk files.
constexpr char kChunkMagic[9] = "MPCHUNK1";
constexpr char kChunkEndMagic[9] = "MPCHEND1";
constexpr uint32_t kChunkFormatVersion = 1;
constexpr size_t kChunkHeaderBytes = 24;
constexpr size_t kChunkFooterBytes = 40;

/// Scalar type of a section's values.
enum class SectionType : uint8_t { Bytes = 0, U32 = 1, U64 = 2, I32 = 3, F32 = 4, F64 = 5 };
/// Size in bytes of one scalar of `t`.
size_t section_type_size(SectionType t);

/// Filters applied before compression (bit flags).
enum SectionFilter : uint8_t {
  kFilterNone = 0,
  kFilterDelta = 1,    ///< integer scalars: differences of consecutive values, zigzag-coded
  kFilterShuffle = 2,  ///< byte shuffle: all first bytes of the scalars, then all seconds...
};

/// How a section's bytes are stored.
enum class SectionCodec : uint8_t { Raw = 0, Lz4 = 1 };

/// One directory entry.
struct SectionInfo {
  std::string name;
  SectionType type = SectionType::Bytes;
  uint8_t components = 1;
  uint8_t filter = kFilterNone;
  SectionCodec codec = SectionCodec::Raw;
  uint64_t count = 0;        ///< elements (each `components` scalars)
  uint64_t offset = 0;       ///< of the stored bytes in the file
  uint64_t raw_size = 0;     ///< bytes before filtering and compression
  uint64_t stored_size = 0;  ///< bytes in the file
  uint64_t checksum = 0;     ///< xxHash64 (seed 0) of the stored bytes
  std::string aux;           ///< small extra bytes (e.g. a property's default value)
};

/// Builds a chunk file in memory.
class ChunkFileWriter {
 public:
  /// @param chunk_id  written in the header
  explicit ChunkFileWriter(uint32_t chunk_id);

  /// Append a section.
  /// @param name        unique within the file, at most 65535 bytes
  /// @param type        scalar type of the values
  /// @param components  scalars per element (1..255)
  /// @param data        count * components scalars
  /// @param count       number of elements
  /// @param filter      SectionFilter bits; kFilterDelta is ignored for float types
  /// @param aux         extra bytes kept in the directory (at most 65535)
  /// @throws InvalidArgument on a duplicate name or a size out of range
  void add(const std::string& name, SectionType type, uint8_t components, const void* data,
           uint64_t count, uint8_t filter = kFilterNone, const std::string& aux = {});
  /// Typed convenience for one-component arrays.
  template <class T>
  void add_array(const std::string& name, SectionType type, const std::vector<T>& v,
                 uint8_t filter = kFilterNone) {
    add(name, type, 1, v.data(), v.size(), filter);
  }

  /// Sum of the raw sizes of the sections added so far.
  uint64_t raw_bytes() const { return raw_bytes_; }
  /// Write directory and footer and hand out the whole file. The writer is spent afterwards.
  std::vector<uint8_t> finish();

 private:
  std::vector<uint8_t> buf_;
  std::vector<SectionInfo> sections_;
  std::vector<uint8_t> scratch_;
  uint64_t raw_bytes_ = 0;
};

/// Reads a chunk file held in memory; checks header, footer and directory on construction and
/// each section's size and checksum when it is read.
class ChunkFileReader {
 public:
  /// @param bytes     the whole file
  /// @param file      file name for messages
  /// @param chunk_id  the chunk the caller expects (named in errors; checked against the header)
  /// @throws CorruptError(file, chunk_id, "header" | "footer" | "directory", ...) naming what
  ///         is wrong (truncated file, bad magic, checksum mismatch, newer version...)
  ChunkFileReader(std::vector<uint8_t> bytes, std::string file, uint32_t chunk_id);

  const std::vector<SectionInfo>& sections() const { return sections_; }
  /// The entry of that name, or null.
  const SectionInfo* find(const std::string& name) const;
  /// Checksum, decompress and unfilter a section: its raw bytes.
  /// @throws CorruptError naming the section on a checksum or size mismatch
  std::vector<uint8_t> read(const SectionInfo& s) const;
  /// Read section `name` as `count` elements of `components` scalars of `type` into a vector of
  /// T (sizeof(T) must equal the element size).
  /// @param count  expected element count, or UINT64_MAX for any
  /// @throws CorruptError naming the section if it is missing or has another type or count
  template <class T>
  std::vector<T> read_array(const std::string& name, SectionType type, uint8_t components = 1,
                            uint64_t count = UINT64_MAX) const {
    const SectionInfo& s = require(name, type, components, count, sizeof(T));
    std::vector<T> out(s.count);
    read_into(s, out.data());
    return out;
  }
  /// Entry `name`, checked: present, of that type and shape.
  /// @param elem_size  bytes per element the caller will store (0 = not checked)
  const SectionInfo& require(const std::string& name, SectionType type, uint8_t components,
                             uint64_t count, size_t elem_size = 0) const;
  /// Check a section's checksum only (no decompression).
  /// @throws CorruptError naming the section on a mismatch
  void check(const SectionInfo& s) const;
  /// Like read() but into caller memory of s.raw_size bytes.
  void read_into(const SectionInfo& s, void* out) const;

  const std::string& file() const { return file_; }
  uint32_t chunk_id() const { return chunk_; }
  uint32_t format_version() const { return version_; }
  /// Size of the whole file and xxHash64 of it (computed on demand).
  uint64_t file_bytes() const { return bytes_.size(); }
  uint64_t file_checksum() const;
  [[noreturn]] void fail(const std::string& section, const std::string& what) const;

 private:
  std::vector<uint8_t> bytes_;
  std::string file_;
  uint32_t chunk_;
  uint32_t version_ = 0;
  std::vector<SectionInfo> sections_;
};

/// xxHash64 (seed 0) of a byte range.
uint64_t xxhash64(const void* data, size_t n);

}  // namespace meshpipe
