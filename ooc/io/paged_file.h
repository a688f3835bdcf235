// Random access to a large temporary file through a small, bounded set of pages (LRU), so
// that an importer can look up vertex records of a file far larger than its memory budget.
#pragma once

#include <cstdint>
#include <list>
#include <string>
#include <unordered_map>
#include <vector>

namespace meshpipe {

/// A file read (and optionally written) through an LRU of fixed-size pages. Not thread-safe.
class PagedFile {
 public:
  /// @param path        the file (created if `writable` and missing)
  /// @param page_bytes  size of one page (e.g. 64 KiB)
  /// @param budget      bytes of pages held at most (at least one page)
  /// @param writable    allow write(); dirty pages are written back on eviction and flush()
  PagedFile(const std::string& path, size_t page_bytes, size_t budget, bool writable);
  ~PagedFile();
  PagedFile(const PagedFile&) = delete;
  PagedFile& operator=(const PagedFile&) = delete;

  /// Copy `n` bytes at `offset` into `dst`; bytes past the end of the file read as zero.
  void read(uint64_t offset, size_t n, void* dst);
  /// Copy `n` bytes from `src` to `offset` (the file grows as needed).
  void write(uint64_t offset, size_t n, const void* src);
  /// Write back every dirty page.
  void flush();
  uint64_t misses() const { return misses_; }

 private:
  struct Page {
    std::vector<char> data;
    bool dirty = false;
    std::list<uint64_t>::iterator lru;
  };
  Page& page(uint64_t index);
  void write_back(uint64_t index, Page& p);

  std::string path_;
  int fd_ = -1;
  size_t page_bytes_, max_pages_;
  bool writable_;
  std::unordered_map<uint64_t, Page> pages_;
  std::list<uint64_t> lru_;  // front = most recent
  uint64_t last_index_ = ~uint64_t(0);
  Page* last_ = nullptr;
  uint64_t misses_ = 0;
};

/// Read `n` bytes at `offset` of an open file descriptor completely (pread loop).
/// @throws IoError naming `path` on failure or short file
void pread_all(int fd, uint64_t offset, size_t n, void* dst, const std::string& path);
/// Write `n` bytes completely (write loop). @throws IoError naming `path`
void write_all(int fd, const void* src, size_t n, const std::string& path);

}  // namespace meshpipe
