#include "ooc/io/publish.h"

#include <fcntl.h>
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>

#include "core/error.h"

namespace meshpipe {

namespace fs = std::filesystem;

namespace {

std::atomic<unsigned> g_counter{0};

/// (stem, extension) of the file name of `path` ("scan", ".ply"); a directory name keeps its
/// extension too ("scan", ".mps").
std::pair<std::string, std::string> split_name(const fs::path& p) {
  fs::path name = p.filename();
  if (name.empty()) name = p.parent_path().filename();  // "dir/"
  return {name.stem().string(), name.extension().string()};
}

fs::path parent_of(const fs::path& p) {
  fs::path q = p;
  if (q.filename().empty()) q = q.parent_path();
  fs::path d = q.parent_path();
  return d.empty() ? fs::path(".") : d;
}

void fsync_dir(const fs::path& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;  // durability is best effort here; the rename itself succeeded
  ::fsync(fd);
  ::close(fd);
}

}  // namespace

std::string partial_path(const std::string& path, const std::string& tag) {
  const fs::path p(path);
  const auto [stem, ext] = split_name(p);
  const std::string name = stem + "." + tag + "-" + std::to_string(::getpid()) + "-" +
                           std::to_string(g_counter.fetch_add(1)) + ext;
  return (parent_of(p) / name).string();
}

void publish(const std::string& partial, const std::string& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec) && !fs::is_empty(path, ec))
    throw IoError("cannot write '" + path + "': it exists already and is not empty");
  if (::rename(partial.c_str(), path.c_str()) != 0)
    throw IoError("cannot rename '" + partial + "' onto '" + path + "': " + std::strerror(errno));
  fsync_dir(parent_of(fs::path(path)));
}

size_t remove_stale_partials(const std::string& path) {
  const fs::path p(path);
  const auto [stem, ext] = split_name(p);
  const std::string prefix = stem + ".";
  size_t removed = 0;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(parent_of(p), ec)) {
    const std::string n = e.path().filename().string();
    if (n.compare(0, prefix.size(), prefix) != 0) continue;
    // "<stem>.<tag>-<pid>-<n><ext>"
    size_t at = std::string::npos;
    for (const char* tag : {"partial-", "import-tmp-"})
      if (n.compare(prefix.size(), std::strlen(tag), tag) == 0)
        at = prefix.size() + std::strlen(tag);
    if (at == std::string::npos) continue;
    char* end = nullptr;
    const long pid = std::strtol(n.c_str() + at, &end, 10);
    if (pid <= 0 || *end != '-') continue;
    if (pid == ::getpid() || ::kill(pid_t(pid), 0) == 0 || errno != ESRCH) continue;  // alive
    std::error_code rm;
    if (fs::remove_all(e.path(), rm) > 0 && !rm) ++removed;
  }
  return removed;
}

}  // namespace meshpipe
