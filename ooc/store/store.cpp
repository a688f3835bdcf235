// The on-disk store: directory layout, atomic durable writes, generations.
#include "ooc/store/store.h"

#include <dirent.h>
#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <set>

#include "ooc/store/chunk_codec.h"
#include "ooc/store/store_io.h"

namespace meshpipe {

// ------------------------------------------------------------------ file helpers

namespace store_io {

std::string os_error(const std::string& what, const std::string& path) {
  return what + " '" + path + "': " + std::strerror(errno);
}

bool exists(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0;
}

std::vector<uint8_t> read_file(const std::string& path) {
  int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw IoError(os_error("cannot open", path));
  struct stat st;
  if (::fstat(fd, &st) != 0) {
    ::close(fd);
    throw IoError(os_error("cannot stat", path));
  }
  std::vector<uint8_t> buf(static_cast<size_t>(st.st_size));
  size_t got = 0;
  while (got < buf.size()) {
    ssize_t r = ::read(fd, buf.data() + got, buf.size() - got);
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) {
      ::close(fd);
      throw IoError(os_error("cannot read", path));
    }
    if (r == 0) break;  // shrank while reading
    got += static_cast<size_t>(r);
  }
  ::close(fd);
  buf.resize(got);
  return buf;
}

void fsync_dir(const std::string& dir) {
  int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) throw IoError(os_error("cannot open directory", dir));
  if (::fsync(fd) != 0 && errno != EINVAL) {
    ::close(fd);
    throw IoError(os_error("cannot fsync directory", dir));
  }
  ::close(fd);
}

void write_file_atomic(const std::string& path, const std::string& tmp, const void* data,
                       size_t n) {
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw IoError(os_error("cannot create", tmp));
  const uint8_t* p = static_cast<const uint8_t*>(data);
  size_t done = 0;
  while (done < n) {
    ssize_t w = ::write(fd, p + done, n - done);
    if (w < 0 && errno == EINTR) continue;
    if (w < 0) {
      std::string msg = os_error("cannot write", tmp);
      ::close(fd);
      ::unlink(tmp.c_str());
      throw IoError(msg);
    }
    done += static_cast<size_t>(w);
  }
  if (::fsync(fd) != 0) {
    std::string msg = os_error("cannot fsync", tmp);
    ::close(fd);
    ::unlink(tmp.c_str());
    throw IoError(msg);
  }
  ::close(fd);
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    std::string msg = os_error("cannot rename onto", path);
    ::unlink(tmp.c_str());
    throw IoError(msg);
  }
  const size_t slash = path.find_last_of('/');
  fsync_dir(slash == std::string::npos ? "." : path.substr(0, slash));
}

std::vector<std::string> list_dir(const std::string& dir) {
  std::vector<std::string> out;
  DIR* d = ::opendir(dir.c_str());
  if (!d) throw IoError(os_error("cannot list", dir));
  while (dirent* e = ::readdir(d)) {
    std::string n = e->d_name;
    if (n != "." && n != "..") out.push_back(n);
  }
  ::closedir(d);
  return out;
}

Manifest read_manifest(const std::string& store) {
  const std::string path = store + "/manifest.json";
  if (!exists(path)) throw IoError("not a MeshPipe store: '" + path + "' is missing");
  std::vector<uint8_t> b = read_file(path);
  return manifest_from_json(std::string(b.begin(), b.end()), path);
}

}  // namespace store_io

using namespace store_io;

namespace {

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::string chunk_file_name(uint32_t id, uint64_t generation) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "chunks/c%06u_g%llu.bin", id,
                static_cast<unsigned long long>(generation));
  return buf;
}

std::string strip_slashes(std::string p) {
  while (p.size() > 1 && p.back() == '/') p.pop_back();
  return p;
}

std::atomic<uint64_t> g_tmp_counter{0};

/// A temporary name for the manifest, unique to this process and call.
std::string manifest_tmp(const std::string& store) {
  return store + "/manifest.json." + std::to_string(::getpid()) + "." +
         std::to_string(g_tmp_counter.fetch_add(1)) + ".tmp";
}

}  // namespace

// Two lock files (flock, advisory) make processes sharing a store safe:
//  - `writer.lock`: held exclusively by the one Store that writes, from its first write until
//    its commit (or its end): a second writer gets an error instead of both committing
//    generations built on the same one, the second silently replacing the first's; and a
//    writer whose generation is not the one on disk any more is refused at its first write.
//  - `readers.lock`: held shared by every open Store; garbage collection removes files of
//    older generations only when it alone holds it, so a reader never loses the files of the
//    generation it opened.
struct Store::Impl {
  std::string path;
  Manifest committed;  ///< what manifest.json holds
  Manifest staged;     ///< what the next commit publishes
  mutable std::mutex mu;
  int reader_fd = -1;  ///< readers.lock, shared (-1: a store we may not create files in)
  int writer_fd = -1;  ///< writer.lock, exclusive once this Store wrote
  ~Impl() {
    if (writer_fd >= 0) ::close(writer_fd);
    if (reader_fd >= 0) ::close(reader_fd);
  }
  /// Takes the writer lock (once); throws if another Store holds it or the store on disk has
  /// moved past the generation this one was opened at. Call with `mu` held.
  void become_writer();
  void release_writer() {
    if (writer_fd < 0) return;
    ::flock(writer_fd, LOCK_UN);
    ::close(writer_fd);
    writer_fd = -1;
  }
  void take_reader_lock() {
    reader_fd = ::open((path + "/readers.lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (reader_fd >= 0) ::flock(reader_fd, LOCK_SH);
  }
};

void Store::Impl::become_writer() {
  if (writer_fd >= 0) return;
  const std::string lock = path + "/writer.lock";
  const int fd = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) throw IoError(os_error("cannot write the store: cannot create", lock));
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    char buf[32] = {0};
    const ssize_t n = ::pread(fd, buf, sizeof buf - 1, 0);
    ::close(fd);
    const long pid = n > 0 ? std::strtol(buf, nullptr, 10) : 0;
    throw IoError("cannot write the store '" + path + "': it is being written by " +
                  (pid == ::getpid() ? std::string("another ChunkedMesh of this process")
                                     : "process " + std::to_string(pid)) +
                  " (one writer at a time; readers are welcome)");
  }
  // Another writer may have committed between our open and now: our staged generation would
  // replace theirs.
  const Manifest on_disk = read_manifest(path);
  if (on_disk.generation != committed.generation) {
    ::flock(fd, LOCK_UN);
    ::close(fd);
    throw IoError("cannot write the store '" + path +
                  "': it was changed by another process "
                  "since it was opened (generation " +
                  std::to_string(on_disk.generation) + " on disk, " +
                  std::to_string(committed.generation) + " here): open it again");
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd, 0) == 0 && ::pwrite(fd, pid.data(), pid.size(), 0) < 0) {
    // the pid is only for the message another writer gets
  }
  writer_fd = fd;
}

Store::Store(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Store::Store(Store&&) noexcept = default;
Store& Store::operator=(Store&&) noexcept = default;
Store::~Store() = default;

Store Store::create(const std::string& path_in) {
  const std::string path = strip_slashes(path_in);
  struct stat st;
  if (::stat(path.c_str(), &st) == 0) {
    if (!S_ISDIR(st.st_mode)) throw IoError("cannot create store '" + path + "': not a directory");
    if (!list_dir(path).empty())
      throw IoError("cannot create store '" + path + "': directory is not empty");
  } else if (::mkdir(path.c_str(), 0755) != 0) {
    throw IoError(os_error("cannot create store directory", path));
  }
  if (::mkdir((path + "/chunks").c_str(), 0755) != 0 && errno != EEXIST)
    throw IoError(os_error("cannot create directory", path + "/chunks"));
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  const std::string text = manifest_to_json(impl->committed);
  write_file_atomic(path + "/manifest.json", manifest_tmp(path), text.data(), text.size());
  impl->take_reader_lock();
  impl->become_writer();
  fsync_dir(path + "/chunks");
  const size_t slash = path.find_last_of('/');
  fsync_dir(slash == std::string::npos ? "." : (slash == 0 ? "/" : path.substr(0, slash)));
  impl->staged = impl->committed;
  return Store(std::move(impl));
}

Store Store::open(const std::string& path_in) {
  auto impl = std::make_unique<Impl>();
  impl->path = strip_slashes(path_in);
  impl->take_reader_lock();  // before reading: a collection then keeps what we read
  impl->committed = read_manifest(impl->path);
  impl->staged = impl->committed;
  return Store(std::move(impl));
}

const std::string& Store::path() const {
  return impl_->path;
}
const Manifest& Store::manifest() const {
  return impl_->staged;
}
Manifest& Store::staged() {
  return impl_->staged;
}

namespace {
/// Decode the chunk file `info` names (under the store at `dir`), checked against the entry.
Chunk read_checked(const std::string& dir, const ChunkInfo& info, uint32_t id) {
  const std::string path = dir + "/" + info.file;
  std::vector<uint8_t> bytes;
  try {
    bytes = read_file(path);
  } catch (const IoError& e) {
    throw CorruptError(path, id, "file", e.what());
  }
  ChunkFileReader reader(std::move(bytes), path, id);
  Chunk c = decode_chunk(reader);
  if (reader.file_bytes() != info.file_bytes)
    reader.fail("file", "file has " + std::to_string(reader.file_bytes()) +
                            " bytes, the manifest says " + std::to_string(info.file_bytes));
  if (reader.file_checksum() != info.checksum)
    reader.fail("file", "whole-file checksum does not match the manifest (a different file?)");
  return c;
}
}  // namespace

Chunk Store::read_chunk(uint32_t id) const {
  ChunkInfo info;
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    if (id >= impl_->staged.chunks.size() || impl_->staged.chunks[id].file.empty())
      throw InvalidArgument("store '" + impl_->path + "' has no chunk " + std::to_string(id));
    info = impl_->staged.chunks[id];
  }
  return read_checked(impl_->path, info, id);
}

Chunk Store::read_level_chunk(uint32_t level, uint32_t index) const {
  ChunkInfo info;
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    const auto& lod = impl_->staged.lod;
    if (level >= lod.size() || index >= lod[level].chunks.size())
      throw InvalidArgument("store '" + impl_->path + "' has no chunk " + std::to_string(index) +
                            " at level of detail " + std::to_string(level) + " (it has " +
                            std::to_string(lod.size()) + " levels)");
    info = lod[level].chunks[index];
  }
  return read_checked(impl_->path, info, info.id);
}

std::vector<ChunkInfo> Store::keep_level_files(uint32_t level) {
  std::vector<ChunkInfo> chunks;
  uint64_t generation;
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    chunks = impl_->staged.chunks;
    impl_->become_writer();
    generation = impl_->committed.generation + 1;
  }
  bool linked = false;
  for (ChunkInfo& c : chunks) {
    if (c.file.empty()) continue;
    char buf[80];
    std::snprintf(buf, sizeof buf, "chunks/l%u_c%06u_g%llu.bin", level, c.id,
                  static_cast<unsigned long long>(generation));
    const std::string from = impl_->path + "/" + c.file, to = impl_->path + "/" + buf;
    // (a name left by an earlier, uncommitted run of this generation belongs to a level that
    // this one replaces)
    ::unlink(to.c_str());
    if (::link(from.c_str(), to.c_str()) == 0) {
      linked = true;
    } else {
      const std::vector<uint8_t> bytes = read_file(from);
      write_file_atomic(to, to + ".tmp", bytes.data(), bytes.size());
    }
    c.file = buf;
  }
  if (linked) fsync_dir(impl_->path + "/chunks");
  return chunks;
}

ChunkInfo Store::write_chunk(const Chunk& chunk) {
  uint64_t generation;
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    impl_->become_writer();
    generation = impl_->committed.generation + 1;
  }
  ChunkInfo info = chunk_info(chunk);
  std::vector<uint8_t> bytes = encode_chunk(chunk, &info.raw_bytes);
  info.file = chunk_file_name(chunk.id, generation);
  info.file_bytes = bytes.size();
  info.checksum = xxhash64(bytes.data(), bytes.size());
  const std::string path = impl_->path + "/" + info.file;
  const std::string tmp = path + "." + std::to_string(::getpid()) + "." +
                          std::to_string(g_tmp_counter.fetch_add(1)) + ".tmp";
  write_file_atomic(path, tmp, bytes.data(), bytes.size());
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    auto& chunks = impl_->staged.chunks;
    if (chunks.size() <= chunk.id) {
      const size_t old = chunks.size();
      chunks.resize(chunk.id + 1);
      for (size_t i = old; i < chunks.size(); ++i) chunks[i].id = static_cast<uint32_t>(i);
    }
    chunks[chunk.id] = info;
  }
  return info;
}

SavedSelection Store::write_selection(const std::string& name, ElementKind kind,
                                      const std::vector<uint8_t>& bytes) {
  if (name.empty()) throw InvalidArgument("a saved selection needs a name");
  uint64_t generation;
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    impl_->become_writer();
    generation = impl_->committed.generation + 1;
  }
  // A file name from the selection name: safe characters kept, a hash for uniqueness.
  std::string safe;
  for (char ch : name.substr(0, 40))
    safe += (std::isalnum(static_cast<unsigned char>(ch)) || ch == '-' || ch == '_') ? ch : '_';
  char hash[17];
  std::snprintf(hash, sizeof hash, "%016llx",
                static_cast<unsigned long long>(xxhash64(name.data(), name.size())));
  SavedSelection sel;
  sel.name = name;
  sel.kind = kind;
  sel.file = "chunks/sel_" + safe + "_" + hash + "_g" + std::to_string(generation) + ".bin";
  sel.bytes = bytes.size();
  sel.checksum = xxhash64(bytes.data(), bytes.size());
  const std::string path = impl_->path + "/" + sel.file;
  const std::string tmp = path + "." + std::to_string(::getpid()) + "." +
                          std::to_string(g_tmp_counter.fetch_add(1)) + ".tmp";
  write_file_atomic(path, tmp, bytes.data(), bytes.size());
  std::lock_guard<std::mutex> lock(impl_->mu);
  auto& v = impl_->staged.selections;
  auto it =
      std::find_if(v.begin(), v.end(), [&](const SavedSelection& x) { return x.name == name; });
  if (it != v.end())
    *it = sel;
  else
    v.push_back(sel);
  return sel;
}

std::vector<uint8_t> Store::read_selection(const std::string& name, ElementKind* kind) const {
  SavedSelection sel;
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    const auto& v = impl_->staged.selections;
    auto it =
        std::find_if(v.begin(), v.end(), [&](const SavedSelection& x) { return x.name == name; });
    if (it == v.end())
      throw InvalidArgument("store '" + impl_->path + "' has no saved selection '" + name + "'");
    sel = *it;
  }
  const std::string path = impl_->path + "/" + sel.file;
  std::vector<uint8_t> bytes;
  try {
    bytes = read_file(path);
  } catch (const IoError& e) {
    throw FormatError(path, "selection '" + name + "'", e.what());
  }
  if (bytes.size() != sel.bytes)
    throw FormatError(path, "selection '" + name + "'",
                      "file has " + std::to_string(bytes.size()) + " bytes, the manifest says " +
                          std::to_string(sel.bytes));
  if (xxhash64(bytes.data(), bytes.size()) != sel.checksum)
    throw FormatError(path, "selection '" + name + "'", "checksum mismatch");
  if (kind) *kind = sel.kind;
  return bytes;
}

bool Store::remove_selection(const std::string& name) {
  std::lock_guard<std::mutex> lock(impl_->mu);
  auto& v = impl_->staged.selections;
  auto it =
      std::find_if(v.begin(), v.end(), [&](const SavedSelection& x) { return x.name == name; });
  if (it == v.end()) return false;
  v.erase(it);
  return true;
}

void Store::commit() {
  std::lock_guard<std::mutex> lock(impl_->mu);
  impl_->become_writer();
  Manifest next = impl_->staged;
  next.format_version = kStoreFormatVersion;
  next.generation = impl_->committed.generation + 1;
  // The store's counts are the sums of its chunks' (what the entries say of them).
  next.vertices = next.faces = next.edges = next.boundary_edges = 0;
  for (const ChunkInfo& c : next.chunks) {
    next.vertices += c.owned_vertices;
    next.faces += c.faces;
    next.edges += c.owned_edges;
    next.boundary_edges += c.boundary_edges;
  }
  const std::string text = manifest_to_json(next);
  write_file_atomic(impl_->path + "/manifest.json", manifest_tmp(impl_->path), text.data(),
                    text.size());
  impl_->committed = next;
  impl_->staged = std::move(next);
  impl_->release_writer();  // nothing is pending: the next write takes the lock again
}

size_t Store::collect_garbage() {
  std::set<std::string> live;
  bool alone = false;  // no other Store has the store open: older generations may go
  bool was_writing = false;
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    was_writing = impl_->writer_fd >= 0;
    impl_->become_writer();
    if (impl_->reader_fd >= 0) {
      alone = ::flock(impl_->reader_fd, LOCK_EX | LOCK_NB) == 0;
      ::flock(impl_->reader_fd, LOCK_SH);  // (a failed conversion may have dropped it)
    }
    for (auto* m : {&impl_->committed, &impl_->staged})
      for (auto& c : m->chunks)
        if (!c.file.empty()) live.insert(c.file);
    for (auto* m : {&impl_->committed, &impl_->staged})
      for (auto& x : m->selections) live.insert(x.file);
    for (auto* m : {&impl_->committed, &impl_->staged})
      for (auto& l : m->lod)
        for (auto& c : l.chunks) live.insert(c.file);
  }
  size_t removed = 0;
  const std::string dir = impl_->path + "/chunks";
  for (const std::string& name : list_dir(dir)) {
    const std::string rel = "chunks/" + name;
    const bool tmp = ends_with(name, ".tmp");  // of a writer that died: we hold the lock
    if (!tmp && (live.count(rel) || !alone)) continue;
    if (::unlink((dir + "/" + name).c_str()) == 0) ++removed;
  }
  for (const std::string& name : list_dir(impl_->path))
    if (name.compare(0, 14, "manifest.json.") == 0 && ends_with(name, ".tmp") &&
        ::unlink((impl_->path + "/" + name).c_str()) == 0)
      ++removed;
  if (removed) fsync_dir(dir);
  if (!was_writing) {
    std::lock_guard<std::mutex> lock(impl_->mu);
    impl_->release_writer();
  }
  return removed;
}

void clone_store(const std::string& from, const std::string& to) {
  namespace fs = std::filesystem;
  if (fs::exists(to)) throw InvalidArgument(to + ": exists already; choose a new store name");
  Store src = Store::open(from);
  fs::create_directories(fs::path(to) / "chunks");
  auto link_or_copy = [&](const std::string& rel) {
    std::error_code ec;
    fs::create_hard_link(fs::path(from) / rel, fs::path(to) / rel, ec);
    if (ec) fs::copy_file(fs::path(from) / rel, fs::path(to) / rel);
  };
  for (auto& c : src.manifest().chunks) link_or_copy(c.file);
  for (auto& s : src.manifest().selections) link_or_copy(s.file);
  Manifest m = src.manifest();
  m.lod.clear();  // the levels' files stay behind
  const std::string text = manifest_to_json(m);
  write_file_atomic(to + "/manifest.json", to + "/manifest.json.tmp", text.data(), text.size());
  fsync_dir(to + "/chunks");
}

}  // namespace meshpipe
