// Helpers shared by the format tests: a sink that records a whole stream (and checks the
// stream contract), exact comparison of two recorded streams, and unique temporary files.
#pragma once

#include <unistd.h>

#include <atomic>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/mesh_stream.h"

namespace meshpipe::test {

/// Forwards the batch calls to on_vertices() / on_faces(), so that a derived class may have
/// data members named `vertices` or `faces`.
class ForwardingSink : public MeshSink {
 public:
  void vertices(const VertexBatch& b) final { on_vertices(b); }
  void faces(const FaceBatch& b) final { on_faces(b); }

 protected:
  virtual void on_vertices(const VertexBatch& b) = 0;
  virtual void on_faces(const FaceBatch& b) = 0;
};

/// Records everything a reader streams; contract violations go to `errors`. Pass it to
/// readers as a MeshSink& (its `faces` member hides the batch call).
class CollectingSink : public ForwardingSink {
 public:
  int begins = 0, ends = 0;
  StreamHeader header;
  ReadStats stats;
  std::vector<double> positions;                  ///< 3 per vertex
  std::vector<std::vector<double>> vertex_attrs;  ///< per header attribute, all vertices
  std::vector<std::vector<uint64_t>> faces;       ///< the indices of each face
  std::vector<std::vector<double>> face_attrs;    ///< per header attribute, all faces
  std::vector<std::vector<double>> corner_attrs;  ///< per header attribute, all corners
  std::vector<std::string> events;                ///< "v FIRST COUNT" / "f FIRST COUNT"
  std::vector<std::string> errors;                ///< stream contract violations

  size_t n_vertices() const { return positions.size() / 3; }
  size_t n_faces() const { return faces.size(); }

  void begin(const StreamHeader& h) override {
    if (begins++ != 0) errors.push_back("begin twice");
    header = h;
    vertex_attrs.assign(h.metadata.vertex_attributes.size(), {});
    face_attrs.assign(h.metadata.face_attributes.size(), {});
    corner_attrs.assign(h.metadata.corner_attributes.size(), {});
  }
  void on_vertices(const VertexBatch& b) override {
    if (begins != 1 || ends != 0) errors.push_back("vertices outside begin/end");
    if (b.first != n_vertices()) errors.push_back("vertex batch not contiguous");
    if (b.attributes.size() != vertex_attrs.size()) errors.push_back("vertex attribute count");
    events.push_back("v " + std::to_string(b.first) + " " + std::to_string(b.count));
    positions.insert(positions.end(), b.positions, b.positions + 3 * b.count);
    for (size_t a = 0; a < vertex_attrs.size() && a < b.attributes.size(); ++a) {
      size_t n = size_t(header.metadata.vertex_attributes[a].components) * b.count;
      vertex_attrs[a].insert(vertex_attrs[a].end(), b.attributes[a], b.attributes[a] + n);
    }
  }
  void on_faces(const FaceBatch& b) override {
    if (begins != 1 || ends != 0) errors.push_back("faces outside begin/end");
    if (b.first != n_faces()) errors.push_back("face batch not contiguous");
    if (b.offsets[0] != 0) errors.push_back("offsets[0] != 0");
    if (b.attributes.size() != face_attrs.size()) errors.push_back("face attribute count");
    if (b.corner_attributes.size() != corner_attrs.size()) errors.push_back("corner attr count");
    events.push_back("f " + std::to_string(b.first) + " " + std::to_string(b.count));
    for (size_t f = 0; f < b.count; ++f) {
      faces.emplace_back(b.indices + b.offsets[f], b.indices + b.offsets[f + 1]);
      for (uint64_t i : faces.back()) {
        if (i >= n_vertices()) errors.push_back("face refers to a vertex not delivered yet");
      }
    }
    for (size_t a = 0; a < face_attrs.size() && a < b.attributes.size(); ++a) {
      size_t n = size_t(header.metadata.face_attributes[a].components) * b.count;
      face_attrs[a].insert(face_attrs[a].end(), b.attributes[a], b.attributes[a] + n);
    }
    for (size_t a = 0; a < corner_attrs.size() && a < b.corner_attributes.size(); ++a) {
      size_t n = size_t(header.metadata.corner_attributes[a].components) * b.offsets[b.count];
      corner_attrs[a].insert(corner_attrs[a].end(), b.corner_attributes[a],
                             b.corner_attributes[a] + n);
    }
  }
  void end(const ReadStats& s) override {
    if (begins != 1 || ends++ != 0) errors.push_back("end without begin, or twice");
    stats = s;
  }
};

/// True if both hold the same doubles bit for bit (so NaN equals NaN, -0 differs from 0).
inline bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}

/// Empty if the two recorded streams carry the same data (batching aside), else what differs.
/// Compares the attribute layouts (name, components, file type), the metadata lists,
/// positions, faces and attribute values exactly; not the source name or the counts.
inline std::string stream_difference(const CollectingSink& a, const CollectingSink& b) {
  const FileMetadata &ma = a.header.metadata, &mb = b.header.metadata;
  auto same_layout = [](const std::vector<AttributeSpec>& x, const std::vector<AttributeSpec>& y) {
    if (x.size() != y.size()) return false;
    for (size_t i = 0; i < x.size(); ++i) {
      if (x[i].name != y[i].name || x[i].components != y[i].components ||
          x[i].file_type != y[i].file_type)
        return false;
    }
    return true;
  };
  if (a.header.precision != b.header.precision) return "precision";
  if (ma.comments != mb.comments) return "comments";
  if (ma.mtllibs != mb.mtllibs) return "mtllibs";
  if (ma.materials != mb.materials) return "materials";
  if (ma.stl_header != mb.stl_header) return "stl_header";
  if (ma.source_format != mb.source_format) return "source_format";
  if (!same_layout(ma.vertex_attributes, mb.vertex_attributes)) return "vertex attribute layout";
  if (!same_layout(ma.face_attributes, mb.face_attributes)) return "face attribute layout";
  if (!same_layout(ma.corner_attributes, mb.corner_attributes)) return "corner attribute layout";
  if (!same_bits(a.positions, b.positions)) return "positions";
  if (a.faces != b.faces) return "faces";
  for (size_t i = 0; i < a.vertex_attrs.size(); ++i) {
    if (!same_bits(a.vertex_attrs[i], b.vertex_attrs[i]))
      return "vertex attribute " + std::to_string(i);
  }
  for (size_t i = 0; i < a.face_attrs.size(); ++i) {
    if (!same_bits(a.face_attrs[i], b.face_attrs[i])) return "face attribute " + std::to_string(i);
  }
  for (size_t i = 0; i < a.corner_attrs.size(); ++i) {
    if (!same_bits(a.corner_attrs[i], b.corner_attrs[i]))
      return "corner attribute " + std::to_string(i);
  }
  return "";
}

/// Streams what `s` holds (filled by a reader, or by hand) into `sink`: begin, one vertex
/// batch, one face batch, end.
inline void replay(const CollectingSink& s, MeshSink& sink) {
  sink.begin(s.header);
  VertexBatch vb;
  vb.count = s.n_vertices();
  vb.positions = s.positions.data();
  for (const auto& a : s.vertex_attrs) vb.attributes.push_back(a.data());
  sink.vertices(vb);
  std::vector<uint64_t> offsets{0}, indices;
  for (const auto& f : s.faces) {
    indices.insert(indices.end(), f.begin(), f.end());
    offsets.push_back(indices.size());
  }
  FaceBatch fb;
  fb.count = s.n_faces();
  fb.offsets = offsets.data();
  fb.indices = indices.data();
  for (const auto& a : s.face_attrs) fb.attributes.push_back(a.data());
  for (const auto& a : s.corner_attrs) fb.corner_attributes.push_back(a.data());
  sink.faces(fb);
  sink.end(s.stats);
}

/// A file under the system temporary directory with a unique name, removed on destruction.
class TempFile {
 public:
  /// @param suffix  end of the file name, e.g. "cube.stl"
  explicit TempFile(const std::string& suffix) {
    static std::atomic<unsigned> counter{0};
    std::random_device rd;
    path_ = (std::filesystem::temp_directory_path() /
             ("meshpipe_test_" + std::to_string(::getpid()) + "_" + std::to_string(rd()) + "_" +
              std::to_string(counter++) + "_" + suffix))
                .string();
  }
  ~TempFile() {
    std::error_code ec;
    std::filesystem::remove(path_, ec);
  }
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;
  const std::string& path() const { return path_; }
  /// Replaces the file's content with `bytes`.
  void write(const std::string& bytes) const {
    std::ofstream out(path_, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), std::streamsize(bytes.size()));
  }
  /// The file's content.
  std::string read() const {
    std::ifstream in(path_, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }

 private:
  std::string path_;
};

/// The message of the FormatError that `reader` throws on a file holding `content`, with the
/// file name replaced by "FILE" (empty if nothing is thrown). Checks that the error names the
/// file first. Used by the format tests with read_obj, read_stl, ...
/// @param name  temporary file name suffix, e.g. "bad.obj" (its extension matters to nobody but
///              the reader)
template <class Reader>
std::string read_error_of(Reader reader, const std::string& name, const std::string& content,
                          bool lenient = false) {
  TempFile file(name);
  file.write(content);
  CollectingSink sink;
  ReadOptions options;
  options.lenient = lenient;
  try {
    reader(file.path(), sink, options);
  } catch (const FormatError& e) {
    EXPECT_EQ(e.file(), file.path());
    std::string m = e.what();
    EXPECT_EQ(m.rfind(file.path() + ":", 0), 0u) << m;
    return "FILE" + m.substr(file.path().size());
  }
  return "";
}

}  // namespace meshpipe::test
