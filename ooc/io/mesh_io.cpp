#include "ooc/io/mesh_io.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>

#include "ooc/io/obj_io.h"
#include "ooc/io/ply_io.h"
#include "ooc/io/publish.h"
#include "ooc/io/stl_io.h"

namespace meshpipe {

FileFormat format_from_path(const std::string& path) {
  const auto dot = path.find_last_of('.');
  std::string ext = dot == std::string::npos ? "" : path.substr(dot + 1);
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext == "ply") return FileFormat::Ply;
  if (ext == "obj") return FileFormat::Obj;
  if (ext == "stl") return FileFormat::Stl;
  throw InvalidArgument(path + ": unknown file type '." + ext +
                        "' (MeshPipe reads and writes .ply, .obj and .stl)");
}

ReadStats read_stream(const std::string& path, MeshSink& sink, const ReadOptions& options) {
  switch (format_from_path(path)) {
    case FileFormat::Ply:
      return read_ply(path, sink, options);
    case FileFormat::Obj:
      return read_obj(path, sink, options);
    case FileFormat::Stl:
      return read_stl(path, sink, options);
  }
  return {};
}

namespace {

/// Keeps the header; reading stops after begin().
class HeaderProbe : public MeshSink {
 public:
  struct Done {};
  void begin(const StreamHeader& h) override {
    header = h;
    throw Done();
  }
  void vertices(const VertexBatch&) override {}
  void faces(const FaceBatch&) override {}
  void end(const ReadStats&) override {}
  StreamHeader header;
};

}  // namespace

StreamHeader read_header(const std::string& path, const ReadOptions& options) {
  HeaderProbe probe;
  ReadOptions quiet = options;
  quiet.progress = nullptr;
  try {
    read_stream(path, probe, quiet);
  } catch (const HeaderProbe::Done&) {
  }
  return probe.header;
}

LoadResult load_mesh(const std::string& path, const ReadOptions& options) {
  LoadResult r;
  MeshBuilder builder(r.mesh);
  read_stream(path, builder, options);
  r.build = builder.report();
  r.read = builder.read_stats();
  return r;
}

namespace {

/// The writer of one format opened on `path`.
std::unique_ptr<MeshSink> format_writer(const std::string& path, const WriteOptions& options) {
  switch (format_from_path(path)) {
    case FileFormat::Ply: {
      PlyWriteOptions o;
      if (!options.ply_format.empty()) {
        if (options.ply_format == "ascii")
          o.format = PlyFormat::Ascii;
        else if (options.ply_format == "binary_little_endian" || options.ply_format == "binary")
          o.format = PlyFormat::BinaryLittleEndian;
        else if (options.ply_format == "binary_big_endian")
          o.format = PlyFormat::BinaryBigEndian;
        else
          throw InvalidArgument("unknown PLY format '" + options.ply_format +
                                "' (ascii, binary_little_endian, binary_big_endian)");
      }
      return std::make_unique<PlyWriter>(path, o);
    }
    case FileFormat::Obj:
      return std::make_unique<ObjWriter>(path);
    case FileFormat::Stl: {
      StlWriteOptions o;
      o.binary = options.stl_binary;
      return std::make_unique<StlWriter>(path, o);
    }
  }
  return nullptr;
}

/// Writes through a format writer opened on a partial name; end() publishes the file under
/// its own name. Destroyed before (an error, a cancellation), it removes the partial file.
class PublishingSink : public MeshSink {
 public:
  PublishingSink(const std::string& path, const WriteOptions& options)
      : path_(path), partial_(partial_path(path)), inner_(format_writer(partial_, options)) {}
  ~PublishingSink() override {
    if (published_) return;
    inner_.reset();  // closes the file
    ::unlink(partial_.c_str());
  }
  void begin(const StreamHeader& h) override { inner_->begin(h); }
  void vertices(const VertexBatch& b) override { inner_->vertices(b); }
  void faces(const FaceBatch& b) override { inner_->faces(b); }
  void end(const ReadStats& stats) override {
    inner_->end(stats);  // writes the rest and closes, throwing if that fails
    inner_.reset();
    const int fd = ::open(partial_.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0 || ::fsync(fd) != 0) {
      const std::string why = std::strerror(errno);
      if (fd >= 0) ::close(fd);
      throw IoError("cannot write '" + path_ + "': fsync failed: " + why);
    }
    ::close(fd);
    publish(partial_, path_);
    published_ = true;
  }

 private:
  std::string path_, partial_;
  std::unique_ptr<MeshSink> inner_;
  bool published_ = false;
};

}  // namespace

std::unique_ptr<MeshSink> make_writer(const std::string& path, const WriteOptions& options) {
  format_from_path(path);  // a bad name fails before anything is created
  return std::make_unique<PublishingSink>(path, options);
}

void save_mesh(const HalfedgeMesh& mesh, const std::string& path, const WriteOptions& options) {
  auto writer = make_writer(path, options);
  EmitOptions eo;
  eo.source = path;
  emit_mesh(mesh, *writer, eo);
}

}  // namespace meshpipe
