#include "ooc/io/convert.h"

#include <chrono>

namespace meshpipe {

namespace {

/// Counts what a stream holds.
class CountingSink : public MeshSink {
 public:
  void begin(const StreamHeader&) override {}
  void vertices(const VertexBatch& b) override { vertices_ += b.count; }
  void faces(const FaceBatch& b) override { faces_ += b.count; }
  void end(const ReadStats&) override {}
  uint64_t vertices_ = 0, faces_ = 0;
};

/// Forwards a stream, filling in counts the reader could not declare, and counting.
class ForwardingSink : public MeshSink {
 public:
  ForwardingSink(MeshSink& out, std::optional<uint64_t> nv, std::optional<uint64_t> nf)
      : out_(out), nv_(nv), nf_(nf) {}
  void begin(const StreamHeader& h) override {
    StreamHeader c = h;
    if (!c.vertex_count && nv_) c.vertex_count = nv_;
    if (!c.face_count && nf_) c.face_count = nf_;
    out_.begin(c);
  }
  void vertices(const VertexBatch& b) override {
    vertices_ += b.count;
    out_.vertices(b);
  }
  void faces(const FaceBatch& b) override {
    faces_ += b.count;
    out_.faces(b);
  }
  void end(const ReadStats& s) override { out_.end(s); }
  uint64_t vertices_ = 0, faces_ = 0;

 private:
  MeshSink& out_;
  std::optional<uint64_t> nv_, nf_;
};

}  // namespace

ConvertReport convert_file(const std::string& in, const std::string& out,
                           const ReadOptions& read_options, const WriteOptions& write_options) {
  const auto t0 = std::chrono::steady_clock::now();
  ConvertReport r;
  std::optional<uint64_t> nv, nf;
  if (format_from_path(out) == FileFormat::Ply) {
    ReadOptions quiet = read_options;
    quiet.progress = nullptr;
    const StreamHeader header = read_header(in, quiet);
    if (!header.vertex_count || !header.face_count) {
      CountingSink counter;
      read_stream(in, counter, quiet);
      nv = counter.vertices_;
      nf = counter.faces_;
      r.passes = 2;
    }
  }
  format_from_path(out);  // fail on a bad output name before creating anything
  auto writer = make_writer(out, write_options);
  ForwardingSink fwd(*writer, nv, nf);
  r.read = read_stream(in, fwd, read_options);
  r.vertices = fwd.vertices_;
  r.faces = fwd.faces_;
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

}  // namespace meshpipe
