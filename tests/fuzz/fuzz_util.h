// Shared pieces of the libFuzzer harnesses (tests/fuzz/fuzz_*.cpp).
//
// The rule every harness follows: a meshpipe::Error (FormatError, IoError, InvalidArgument,
// BudgetError...) is the expected answer to a bad input; any other exception escapes
// LLVMFuzzerTestOneInput and libFuzzer reports it as a crash, as it does a sanitizer report, a
// hang (-timeout) or an allocation beyond -rss_limit_mb / -malloc_limit_mb. Every check of a
// result that fails calls fuzz_fail(), which aborts with a message.
#pragma once

#include <sys/mman.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <tbb/global_control.h>

#include "core/error.h"
#include "core/halfedge_mesh.h"
#include "core/mesh_builder.h"
#include "core/mesh_stream.h"

namespace meshpipe::fuzz {

/// Report a broken invariant and abort (libFuzzer saves the input as a crash).
[[noreturn]] inline void fuzz_fail(const std::string& what) {
  std::fprintf(stderr, "fuzz check failed: %s\n", what.c_str());
  std::fflush(stderr);
  std::abort();
}

#define FUZZ_CHECK(cond, what)                                   \
  do {                                                           \
    if (!(cond)) ::meshpipe::fuzz::fuzz_fail(std::string(what)); \
  } while (0)

/// One thread for TBB: runs are reproducible, and the fuzzer shares the machine.
inline void single_thread() {
  static tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
}

/// A file in memory (memfd) that this process rewrites for every input, for the readers that
/// take a path. path() stays the same for the life of the process.
class InputFile {
 public:
  explicit InputFile(const char* name) {
    fd_ = memfd_create(name, 0);
    if (fd_ < 0) fuzz_fail("memfd_create failed");
    path_ = "/proc/self/fd/" + std::to_string(fd_);
  }
  ~InputFile() { close(fd_); }
  InputFile(const InputFile&) = delete;
  InputFile& operator=(const InputFile&) = delete;

  /// Replace the content by `size` bytes at `data`; returns path().
  const std::string& write(const uint8_t* data, size_t size) {
    if (ftruncate(fd_, 0) != 0) fuzz_fail("ftruncate failed");
    size_t done = 0;
    while (done < size) {
      const ssize_t n = pwrite(fd_, data + done, size - done, static_cast<off_t>(done));
      if (n <= 0) fuzz_fail("pwrite failed");
      done += static_cast<size_t>(n);
    }
    return path_;
  }
  const std::string& path() const { return path_; }

 private:
  int fd_ = -1;
  std::string path_;
};

/// Where CheckingSink puts the sum of the attribute values it reads.
inline volatile double touched = 0;

/// A sink that checks the stream contract of core/mesh_stream.h (order of calls, contiguous
/// batches, attribute arrays as the header announces, indices of vertices already delivered,
/// finite positions, faces of 3 or more corners, every declared element delivered or counted
/// as skipped) and forwards everything
/// to a MeshBuilder, so that end() builds the mesh.
class CheckingSink : public MeshSink {
 public:
  explicit CheckingSink(HalfedgeMesh& mesh) : builder_(mesh) {}

  void begin(const StreamHeader& h) override {
    FUZZ_CHECK(begins_++ == 0, "begin() twice");
    header_ = h;
    for (const auto* list : {&h.metadata.vertex_attributes, &h.metadata.face_attributes,
                             &h.metadata.corner_attributes})
      for (const AttributeSpec& a : *list)
        FUZZ_CHECK(
            a.components >= 1 && a.components <= 4,
            "attribute '" + a.name + "' has " + std::to_string(a.components) + " components");
    builder_.begin(h);
  }
  void vertices(const VertexBatch& b) override {
    FUZZ_CHECK(begins_ == 1 && !ended_, "vertices() outside begin/end");
    FUZZ_CHECK(b.first == vertices_, "vertex batch not contiguous");
    FUZZ_CHECK(b.attributes.size() == header_.metadata.vertex_attributes.size(),
               "vertex batch attribute count");
    for (size_t i = 0; i < 3 * b.count; ++i)
      FUZZ_CHECK(std::isfinite(b.positions[i]), "non-finite position delivered");
    touch(header_.metadata.vertex_attributes, b.attributes, b.count);
    vertices_ += b.count;
    builder_.vertices(b);
  }
  void faces(const FaceBatch& b) override {
    FUZZ_CHECK(begins_ == 1 && !ended_, "faces() outside begin/end");
    FUZZ_CHECK(b.first == faces_, "face batch not contiguous");
    FUZZ_CHECK(b.offsets[0] == 0, "offsets[0] != 0");
    FUZZ_CHECK(b.attributes.size() == header_.metadata.face_attributes.size(),
               "face batch attribute count");
    FUZZ_CHECK(b.corner_attributes.size() == header_.metadata.corner_attributes.size(),
               "face batch corner attribute count");
    for (size_t f = 0; f < b.count; ++f) {
      FUZZ_CHECK(b.offsets[f + 1] >= b.offsets[f] + 3, "face with fewer than 3 corners");
      for (uint64_t k = b.offsets[f]; k < b.offsets[f + 1]; ++k)
        FUZZ_CHECK(b.indices[k] < vertices_, "face index " + std::to_string(b.indices[k]) +
                                                 " of a vertex not delivered (" +
                                                 std::to_string(vertices_) + " so far)");
    }
    touch(header_.metadata.face_attributes, b.attributes, b.count);
    touch(header_.metadata.corner_attributes, b.corner_attributes, b.offsets[b.count]);
    faces_ += b.count;
    builder_.faces(b);
  }
  void end(const ReadStats& s) override {
    FUZZ_CHECK(begins_ == 1 && !ended_, "end() without begin or twice");
    ended_ = true;
    FUZZ_CHECK(s.vertices == vertices_, "stats.vertices differs from the vertices delivered");
    FUZZ_CHECK(s.faces == faces_, "stats.faces differs from the faces delivered");
    // Every declared element is delivered or counted as skipped.
    auto check_count = [&](const std::optional<uint64_t>& declared, uint64_t got, uint64_t skipped,
                           const char* what) {
      if (!declared) return;
      FUZZ_CHECK(got + skipped == *declared, std::to_string(got) + " " + what + " delivered and " +
                                                 std::to_string(skipped) + " skipped of the " +
                                                 std::to_string(*declared) + " declared");
    };
    check_count(header_.vertex_count, vertices_, s.skipped_vertices, "vertices");
    check_count(header_.face_count, faces_, s.skipped_faces, "faces");
    builder_.end(s);
  }

  bool ended() const { return ended_; }

 private:
  /// Read every attribute value (the sanitizers see a short array) and sum it somewhere.
  static void touch(const std::vector<AttributeSpec>& specs, const std::vector<const double*>& a,
                    size_t n) {
    double sum = 0;
    for (size_t k = 0; k < specs.size(); ++k)
      for (size_t i = 0; i < n * size_t(specs[k].components); ++i) sum += a[k][i];
    touched = sum;
  }

  MeshBuilder builder_;
  StreamHeader header_;
  int begins_ = 0;
  bool ended_ = false;
  uint64_t vertices_ = 0, faces_ = 0;
};

/// Read `path` with `read` (read_ply, read_obj or read_stl) into a CheckingSink and check the
/// topology of the mesh built. A meshpipe::Error is an expected outcome.
template <class Reader>
void read_and_check(Reader read, const std::string& path, const ReadOptions& options) {
  HalfedgeMesh mesh;
  CheckingSink sink(mesh);
  ReadStats stats;
  try {
    stats = read(path, sink, options);
  } catch (const Error&) {
    return;
  }
  FUZZ_CHECK(sink.ended(), "the reader returned without end()");
  const TopologyCheck t = mesh.check_topology();
  FUZZ_CHECK(t.ok(), "built mesh fails check_topology: " + t.errors.front());
}

}  // namespace meshpipe::fuzz
