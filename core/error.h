// Error types of MeshPipe. Each maps onto one Python exception in the bindings:
// FormatError (and CorruptError, a damaged store) -> ValueError, IoError -> OSError,
// BudgetError -> MemoryError,
// Cancelled -> KeyboardInterrupt, TopologyError -> ValueError, InvalidArgument -> ValueError,
// OutOfRange -> IndexError, Busy -> ValueError,
// BufferInUse -> BufferError.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>

namespace meshpipe {

/// Base of every MeshPipe error.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Malformed input: the message names the file and the line or byte offset.
class FormatError : public Error {
 public:
  /// @param file   the file being read
  /// @param where  "line N" or "byte N" (may be empty)
  /// @param what   what is wrong, in words a user understands
  FormatError(const std::string& file, const std::string& where, const std::string& what)
      : Error(file + (where.empty() ? "" : ":" + where) + ": " + what),
        file_(file),
        where_(where) {}
  const std::string& file() const { return file_; }
  const std::string& where() const { return where_; }

 private:
  std::string file_, where_;
};

/// A file could not be opened, read or written (the operating system said no).
class IoError : public Error {
 public:
  using Error::Error;
};

/// An operation was given arguments or a mesh it cannot work on (bad handle, wrong size...).
class InvalidArgument : public Error {
 public:
  using Error::Error;
};

/// A handle or index that names no element of the mesh (Python: IndexError).
class OutOfRange : public InvalidArgument {
 public:
  using InvalidArgument::InvalidArgument;
};

/// A call on a mesh refused because another operation is using the mesh (a call from inside
/// its callback, or from another thread) (Python: ValueError).
class Busy : public InvalidArgument {
 public:
  using InvalidArgument::InvalidArgument;
};

/// A change of a mesh's element arrays refused while numpy views of them exist (Python:
/// BufferError, as bytearray raises when resized while exported).
class BufferInUse : public Busy {
 public:
  using Busy::Busy;
};

/// The memory budget cannot be met.
class BudgetError : public Error {
 public:
  using Error::Error;
};

/// A long operation was cancelled by its progress callback.
class Cancelled : public Error {
 public:
  Cancelled() : Error("operation cancelled") {}
};

/// A face cannot be added (or an operation done) without breaking the halfedge structure.
class TopologyError : public Error {
 public:
  using Error::Error;
};

/// A corrupt or unreadable part of a store: names the file, the chunk and the section.
class CorruptError : public FormatError {
 public:
  CorruptError(const std::string& file, uint32_t chunk, const std::string& section,
               const std::string& what)
      : FormatError(file, "chunk " + std::to_string(chunk) + " section '" + section + "'", what),
        chunk_(chunk),
        section_(section),
        detail_(what) {}
  uint32_t chunk() const { return chunk_; }
  const std::string& section() const { return section_; }
  /// What is wrong, without file, chunk and section.
  const std::string& detail() const { return detail_; }

 private:
  uint32_t chunk_;
  std::string section_;
  std::string detail_;
};

inline std::string line_at(uint64_t line) {
  return "line " + std::to_string(line);
}
inline std::string byte_at(uint64_t offset) {
  return "byte " + std::to_string(offset);
}

}  // namespace meshpipe
