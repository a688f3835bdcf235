#include "ooc/io/paged_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "core/error.h"

namespace meshpipe {

void pread_all(int fd, uint64_t offset, size_t n, void* dst, const std::string& path) {
  char* p = static_cast<char*>(dst);
  while (n > 0) {
    ssize_t r = ::pread(fd, p, n, static_cast<off_t>(offset));
    if (r < 0) {
      if (errno == EINTR) continue;
      throw IoError(path + ": read failed at byte " + std::to_string(offset) + ": " +
                    std::strerror(errno));
    }
    if (r == 0) throw IoError(path + ": unexpected end of file at byte " + std::to_string(offset));
    p += r;
    n -= static_cast<size_t>(r);
    offset += static_cast<uint64_t>(r);
  }
}

void write_all(int fd, const void* src, size_t n, const std::string& path) {
  const char* p = static_cast<const char*>(src);
  while (n > 0) {
    ssize_t r = ::write(fd, p, n);
    if (r < 0) {
      if (errno == EINTR) continue;
      throw IoError(path + ": write failed: " + std::strerror(errno));
    }
    p += r;
    n -= static_cast<size_t>(r);
  }
}

PagedFile::PagedFile(const std::string& path, size_t page_bytes, size_t budget, bool writable)
    : path_(path),
      page_bytes_(page_bytes),
      max_pages_(std::max<size_t>(1, budget / page_bytes)),
      writable_(writable) {
  fd_ = ::open(path.c_str(), writable ? (O_RDWR | O_CREAT) : O_RDONLY, 0644);
  if (fd_ < 0) throw IoError(path + ": cannot open: " + std::strerror(errno));
}

PagedFile::~PagedFile() {
  try {
    flush();
  } catch (...) {
  }
  if (fd_ >= 0) ::close(fd_);
}

void PagedFile::write_back(uint64_t index, Page& p) {
  if (!p.dirty) return;
  const uint64_t off = index * page_bytes_;
  const char* d = p.data.data();
  size_t n = page_bytes_;
  while (n > 0) {
    ssize_t r = ::pwrite(fd_, d, n, static_cast<off_t>(off + (page_bytes_ - n)));
    if (r < 0) {
      if (errno == EINTR) continue;
      throw IoError(path_ + ": write failed: " + std::strerror(errno));
    }
    d += r;
    n -= static_cast<size_t>(r);
  }
  p.dirty = false;
}

PagedFile::Page& PagedFile::page(uint64_t index) {
  if (index == last_index_) return *last_;
  auto it = pages_.find(index);
  if (it != pages_.end()) {
    lru_.splice(lru_.begin(), lru_, it->second.lru);
    last_index_ = index;
    last_ = &it->second;
    return it->second;
  }
  ++misses_;
  if (pages_.size() >= max_pages_) {
    const uint64_t victim = lru_.back();
    auto v = pages_.find(victim);
    write_back(victim, v->second);
    lru_.pop_back();
    pages_.erase(v);
  }
  Page& p = pages_[index];
  p.data.assign(page_bytes_, 0);
  // Read what exists of the page (a short read past the end leaves zeros).
  size_t got = 0;
  while (got < page_bytes_) {
    ssize_t r = ::pread(fd_, p.data.data() + got, page_bytes_ - got,
                        static_cast<off_t>(index * page_bytes_ + got));
    if (r < 0) {
      if (errno == EINTR) continue;
      throw IoError(path_ + ": read failed: " + std::strerror(errno));
    }
    if (r == 0) break;
    got += static_cast<size_t>(r);
  }
  lru_.push_front(index);
  p.lru = lru_.begin();
  last_index_ = index;
  last_ = &p;
  return p;
}

void PagedFile::read(uint64_t offset, size_t n, void* dst) {
  char* out = static_cast<char*>(dst);
  while (n > 0) {
    const uint64_t idx = offset / page_bytes_;
    const size_t in = static_cast<size_t>(offset % page_bytes_);
    const size_t k = std::min(n, page_bytes_ - in);
    std::memcpy(out, page(idx).data.data() + in, k);
    out += k;
    offset += k;
    n -= k;
  }
}

void PagedFile::write(uint64_t offset, size_t n, const void* src) {
  if (!writable_) throw InvalidArgument(path_ + ": paged file opened read-only");
  const char* in = static_cast<const char*>(src);
  while (n > 0) {
    const uint64_t idx = offset / page_bytes_;
    const size_t o = static_cast<size_t>(offset % page_bytes_);
    const size_t k = std::min(n, page_bytes_ - o);
    Page& p = page(idx);
    std::memcpy(p.data.data() + o, in, k);
    p.dirty = true;
    in += k;
    offset += k;
    n -= k;
  }
}

void PagedFile::flush() {
  for (auto& [i, p] : pages_) write_back(i, p);
}

}  // namespace meshpipe
