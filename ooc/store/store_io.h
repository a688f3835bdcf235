// Internal file helpers of the store (store.cpp, verify.cpp). Not part of the public API.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "ooc/store/manifest.h"

namespace meshpipe {
namespace store_io {

/// "what 'path': strerror(errno)".
std::string os_error(const std::string& what, const std::string& path);
bool exists(const std::string& path);
/// The whole file. @throws IoError if it cannot be opened or read
std::vector<uint8_t> read_file(const std::string& path);
/// fsync a directory (so that renames and new names in it are durable).
void fsync_dir(const std::string& dir);
/// Write `n` bytes to `tmp`, fsync, rename onto `path`, fsync the directory of `path`.
/// @throws IoError (the temporary is removed)
void write_file_atomic(const std::string& path, const std::string& tmp, const void* data, size_t n);
/// Names in a directory ("." and ".." left out). @throws IoError
std::vector<std::string> list_dir(const std::string& dir);
/// Read and parse `store`/manifest.json.
/// @throws IoError if it is missing, FormatError if it is bad
Manifest read_manifest(const std::string& store);

}  // namespace store_io
}  // namespace meshpipe
