// Wavefront OBJ reading and writing.
//
// Format reference: Wavefront Technologies, "Object Files (.obj)", Appendix B1 of the Advanced
// Visualizer manual. The parser is hand-written for speed: the file is read with fread in 4 MiB
// chunks, lines are found with memchr, numbers are parsed with std::from_chars; no iostreams.
#include "ooc/io/obj_io.h"

#include <algorithm>
#include <array>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string_view>
#include <unordered_map>
#include <utility>

#include "core/error.h"

namespace meshpipe {
namespace {

// Bytes read or written at a time. The fuzz build reads little at a time, so that inputs of a
// few kilobytes cross buffer boundaries and a read of one costs no 4 MiB of fresh pages.
#ifdef MESHPIPE_FUZZ_BUFFERS
constexpr size_t kChunk = 64;
#else
constexpr size_t kChunk = size_t(4) << 20;
#endif
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kNaN3[3] = {kNaN, kNaN, kNaN};

/// Appends n (<= 3) values; cheaper than vector::insert for so few.
inline void append(std::vector<double>& v, const double* x, int n) {
  for (int i = 0; i < n; ++i) v.push_back(x[i]);
}
/// Appends n (<= 3) values rounded to float (the declared type of OBJ attributes).
inline void append_float(std::vector<double>& v, const double* x, int n) {
  for (int i = 0; i < n; ++i) v.push_back(double(float(x[i])));
}

std::string os_error(const std::string& what, const std::string& path) {
  return what + " " + path + ": " + std::strerror(errno);
}

// ------------------------------------------------------------------------------------------
// Input: physical lines from big buffered reads, then statements (continuations joined).

class LineReader {
 public:
  explicit LineReader(const std::string& path) : path_(path), buf_(kChunk) {
    file_ = std::fopen(path.c_str(), "rb");
    if (!file_) throw IoError(os_error("cannot open", path));
    if (std::fseek(file_, 0, SEEK_END) == 0) {
      long size = std::ftell(file_);
      if (size > 0) size_ = uint64_t(size);
    }
    std::fseek(file_, 0, SEEK_SET);
  }
  ~LineReader() { std::fclose(file_); }
  LineReader(const LineReader&) = delete;
  LineReader& operator=(const LineReader&) = delete;

  /// Next physical line without its "\n" or "\r\n"; false at the end of the file.
  bool next(std::string_view& line) {
    for (;;) {
      const char* begin = buf_.data() + pos_;
      const void* nl = std::memchr(begin, '\n', end_ - pos_);
      if (nl) {
        const char* e = static_cast<const char*>(nl);
        pos_ = size_t(e - buf_.data()) + 1;
        return emit(begin, e, line);
      }
      if (eof_) {
        if (pos_ == end_) return false;
        pos_ = end_;
        return emit(begin, buf_.data() + end_, line);
      }
      refill();
    }
  }
  /// Number of the line last returned by next(), 1-based.
  uint64_t line_number() const { return line_; }
  /// Bytes of the file consumed so far.
  uint64_t consumed() const { return base_ + pos_; }
  uint64_t size() const { return size_; }

 private:
  bool emit(const char* b, const char* e, std::string_view& line) {
    ++line_;
    if (e > b && e[-1] == '\r') --e;
    if (line_ == 1 && e - b >= 3 && std::memcmp(b, "\xEF\xBB\xBF", 3) == 0) b += 3;  // BOM
    line = std::string_view(b, size_t(e - b));
    return true;
  }
  void refill() {
    size_t rest = end_ - pos_;
    if (rest == buf_.size()) buf_.resize(buf_.size() * 2);  // a line longer than the buffer
    std::memmove(buf_.data(), buf_.data() + pos_, rest);
    base_ += pos_;
    pos_ = 0;
    end_ = rest;
    size_t got = std::fread(buf_.data() + end_, 1, buf_.size() - end_, file_);
    if (got == 0) {
      if (std::ferror(file_)) throw IoError(os_error("cannot read", path_));
      eof_ = true;
    }
    end_ += got;
  }

  std::string path_;
  std::FILE* file_ = nullptr;
  std::vector<char> buf_;
  size_t pos_ = 0, end_ = 0;
  uint64_t base_ = 0, line_ = 0, size_ = 0;
  bool eof_ = false;
};

inline bool is_space(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v';
}
inline const char* skip_space(const char* p, const char* e) {
  while (p < e && is_space(*p)) ++p;
  return p;
}
inline const char* skip_token(const char* p, const char* e) {
  while (p < e && !is_space(*p)) ++p;
  return p;
}

/// Statements: physical lines with `\` continuations joined (the backslash becomes a space).
/// Comment lines never continue (a `#` line ending in `\` is common in exported paths).
class StatementReader {
 public:
  explicit StatementReader(const std::string& path) : lines_(path) {}

  /// Next statement; `first_line` gets the number of its first physical line.
  bool next(std::string_view& s, uint64_t& first_line) {
    std::string_view line;
    if (!lines_.next(line)) return false;
    first_line = lines_.line_number();
    if (!continues(line)) {
      s = line;
      return true;
    }
    joined_.clear();
    for (;;) {
      size_t end = line.find_last_not_of(" \t\f\v");
      joined_.append(line.data(), end);  // without the backslash
      joined_.push_back(' ');
      if (!lines_.next(line)) break;
      if (!continues(line)) {
        joined_.append(line.data(), line.size());
        break;
      }
    }
    s = joined_;
    return true;
  }
  const LineReader& lines() const { return lines_; }

 private:
  static bool continues(std::string_view line) {
    size_t end = line.find_last_not_of(" \t\f\v");
    if (end == std::string_view::npos || line[end] != '\\') return false;
    const char* p = skip_space(line.data(), line.data() + line.size());
    return *p != '#';
  }

  LineReader lines_;
  std::string joined_;
};

// ------------------------------------------------------------------------------------------
// What the first pass finds.

struct ObjScan {
  uint64_t vertices = 0, faces = 0, texcoords = 0, normals = 0;
  bool colors = false, corner_texcoords = false, corner_normals = false, usemtl = false;
  std::vector<std::string> comments, mtllibs, materials;
};

enum class Keyword { Vertex, TexCoord, Normal, Face, MtlLib, UseMtl, Comment, Empty, Other };

/// Classifies the statement [p, e); `p` is moved past the keyword.
Keyword keyword(const char*& p, const char* e) {
  p = skip_space(p, e);
  if (p == e) return Keyword::Empty;
  if (*p == '#') {
    ++p;
    return Keyword::Comment;
  }
  const char* k = p;
  p = skip_token(p, e);
  std::string_view w(k, size_t(p - k));
  if (w.size() == 1) {
    if (w[0] == 'v') return Keyword::Vertex;
    if (w[0] == 'f') return Keyword::Face;
  } else if (w.size() == 2) {
    if (w == "vt") return Keyword::TexCoord;
    if (w == "vn") return Keyword::Normal;
    if (w == "fo") return Keyword::Face;  // obsolete spelling of f in the spec
  } else if (w == "mtllib") {
    return Keyword::MtlLib;
  } else if (w == "usemtl") {
    return Keyword::UseMtl;
  }
  return Keyword::Other;
}

std::string_view trimmed(const char* p, const char* e) {
  p = skip_space(p, e);
  while (e > p && is_space(e[-1])) --e;
  return std::string_view(p, size_t(e - p));
}

ObjScan scan_obj(const std::string& path, const ProgressFn& progress) {
  ObjScan scan;
  StatementReader reader(path);
  std::unordered_map<std::string, int> material_index;
  bool data_seen = false;
  std::string_view s;
  uint64_t line = 0, count = 0;
  while (reader.next(s, line)) {
    if (progress && (++count & 0xFFFF) == 0 && reader.lines().size() > 0) {
      if (!progress(0.1 * double(reader.lines().consumed()) / double(reader.lines().size())))
        throw Cancelled();
    }
    const char* p = s.data();
    const char* e = p + s.size();
    Keyword k = keyword(p, e);
    if (k == Keyword::Empty) continue;
    if (k == Keyword::Comment) {
      if (!data_seen) {
        if (p < e && *p == ' ') ++p;
        scan.comments.emplace_back(p, size_t(e - p));
      }
      continue;
    }
    data_seen = true;
    switch (k) {
      case Keyword::Vertex: {
        ++scan.vertices;
        if (!scan.colors) {
          int n = 0;
          for (p = skip_space(p, e); p < e && *p != '#'; p = skip_space(skip_token(p, e), e)) ++n;
          if (n == 6) scan.colors = true;
        }
        break;
      }
      case Keyword::Face: {
        ++scan.faces;
        if (scan.corner_texcoords && scan.corner_normals) break;
        if (!std::memchr(p, '/', size_t(e - p))) break;  // the common `f a b c`
        // A corner uses vt if its first '/' is followed by something else than '/' or a space,
        // vn if its second '/' is followed by something (same rule as the parser).
        while ((p = skip_space(p, e)) < e && *p != '#') {
          const char* t = skip_token(p, e);
          const char* s1 = static_cast<const char*>(std::memchr(p, '/', size_t(t - p)));
          if (s1) {
            if (s1 + 1 < t && s1[1] != '/') scan.corner_texcoords = true;
            const char* s2 = static_cast<const char*>(std::memchr(s1 + 1, '/', size_t(t - s1 - 1)));
            if (s2 && s2 + 1 < t) scan.corner_normals = true;
          }
          p = t;
        }
        break;
      }
      case Keyword::TexCoord:
        ++scan.texcoords;
        break;
      case Keyword::Normal:
        ++scan.normals;
        break;
      case Keyword::MtlLib:
        while ((p = skip_space(p, e)) < e) {
          const char* t = skip_token(p, e);
          std::string name(p, size_t(t - p));
          if (std::find(scan.mtllibs.begin(), scan.mtllibs.end(), name) == scan.mtllibs.end())
            scan.mtllibs.push_back(std::move(name));
          p = t;
        }
        break;
      case Keyword::UseMtl: {
        std::string name(trimmed(p, e));
        if (name.empty()) break;  // the second pass reports it
        scan.usemtl = true;
        if (material_index.emplace(name, int(scan.materials.size())).second)
          scan.materials.push_back(std::move(name));
        break;
      }
      default:
        break;
    }
  }
  return scan;
}

// ------------------------------------------------------------------------------------------
// Second pass: parse and stream.

class ObjParser {
 public:
  ObjParser(const std::string& path, MeshSink& sink, const ReadOptions& options, ObjScan scan)
      : path_(path), sink_(sink), options_(options), scan_(std::move(scan)), reader_(path) {
    for (size_t i = 0; i < scan_.materials.size(); ++i) material_index_[scan_.materials[i]] = i;
    if (scan_.corner_texcoords) vt_.reserve(2 * scan_.texcoords);
    if (scan_.corner_normals) vn_.reserve(3 * scan_.normals);
    size_t batch = std::min<size_t>(options_.batch_size, size_t(1) << 20);
    vpos_.reserve(3 * batch);
    if (scan_.colors) vcolor_.reserve(3 * batch);
    foffsets_.reserve(batch + 1);
    findices_.reserve(3 * batch);
  }

  ReadStats run() {
    StreamHeader header;
    header.source = path_;
    if (!options_.lenient) {
      header.vertex_count = scan_.vertices;
      header.face_count = scan_.faces;
    }
    header.precision = Precision::Float64;
    FileMetadata& md = header.metadata;
    md.source_format = "obj";
    md.comments = scan_.comments;
    md.mtllibs = scan_.mtllibs;
    md.materials = scan_.materials;
    if (scan_.colors)
      md.vertex_attributes.push_back({"color", 3, ScalarType::Float32, {"red", "green", "blue"}});
    if (scan_.usemtl)
      md.face_attributes.push_back({"material", 1, ScalarType::Int32, {"material"}});
    if (scan_.corner_texcoords)
      md.corner_attributes.push_back({"texcoord", 2, ScalarType::Float32, {"u", "v"}});
    if (scan_.corner_normals)
      md.corner_attributes.push_back({"normal", 3, ScalarType::Float32, {"nx", "ny", "nz"}});
    sink_.begin(header);

    std::string_view s;
    while (reader_.next(s, line_)) statement(s);
    flush_faces();
    flush_vertices();
    stats_.bytes = reader_.lines().consumed();
    if (!options_.lenient && (stats_.vertices != scan_.vertices || stats_.faces != scan_.faces))
      throw FormatError(path_, "", "the file changed while it was being read");
    if (options_.progress && !options_.progress(1.0)) throw Cancelled();
    sink_.end(stats_);
    return stats_;
  }

 private:
  [[noreturn]] void fail(const std::string& what) const {
    throw FormatError(path_, line_at(line_), what);
  }
  size_t column(const char* p) const { return size_t(p - stmt_begin_) + 1; }

  void statement(std::string_view s) {
    const char* p = s.data();
    const char* e = p + s.size();
    stmt_begin_ = p;
    switch (keyword(p, e)) {
      case Keyword::Vertex:
        vertex(p, e);
        break;
      case Keyword::TexCoord:
        texcoord(p, e);
        break;
      case Keyword::Normal:
        normal(p, e);
        break;
      case Keyword::Face:
        face(p, e);
        break;
      case Keyword::MtlLib:
        break;  // names collected by the first pass
      case Keyword::UseMtl: {
        std::string_view name = trimmed(p, e);
        if (name.empty()) fail("usemtl without a material name");
        auto it = material_index_.find(std::string(name));
        if (it == material_index_.end()) fail("the file changed while it was being read");
        material_ = int(it->second);
        break;
      }
      case Keyword::Comment:
      case Keyword::Empty:
        break;
      case Keyword::Other:
        ++stats_.ignored_lines;
        break;
    }
  }

  /// Parses up to `max` numbers of [p, e) into `out`; returns how many there were (max + 1
  /// if there are more).
  int numbers(const char* p, const char* e, double* out, int max) {
    int n = 0;
    while ((p = skip_space(p, e)) < e && *p != '#') {  // a '#' starts a trailing comment
      if (n == max) return max + 1;
      const char* t = skip_token(p, e);
      const char* q = p;
      if (*q == '+' && q + 1 < t && q[1] != '-' && q[1] != '+') ++q;  // from_chars takes no '+'
      auto r = std::from_chars(q, t, out[n]);
      if (r.ec == std::errc::result_out_of_range && r.ptr == t) {
        fail("number out of range \"" + std::string(p, t) + "\" at column " +
             std::to_string(column(p)));
      }
      if (r.ec != std::errc() || r.ptr != t) {
        fail("malformed number \"" + std::string(p, t) + "\" at column " +
             std::to_string(column(p)));
      }
      ++n;
      p = t;
    }
    return n;
  }

  void vertex(const char* p, const char* e) {
    double x[6];
    int n = numbers(p, e, x, 6);
    if (n != 3 && n != 4 && n != 6) {
      fail("a vertex needs 3, 4 (x y z w) or 6 (x y z r g b) numbers, found " +
           (n > 6 ? std::string("more than 6") : std::to_string(n)));
    }
    uint64_t index = file_vertices_++;
    if (!std::isfinite(x[0]) || !std::isfinite(x[1]) || !std::isfinite(x[2])) {
      if (!options_.lenient) {
        fail("vertex " + std::to_string(index + 1) + " has a NaN or infinite coordinate");
      }
      skipped_.push_back(index);
      ++stats_.skipped_vertices;
      return;
    }
    if (n == 4 && x[3] != 1.0 && !w_warned_) {
      w_warned_ = true;
      stats_.warnings.push_back(path_ + ":" + line_at(line_) +
                                ": vertex weights (v x y z w) are not kept");
    }
    append(vpos_, x, 3);
    if (scan_.colors) {
      if (n == 6) {
        append_float(vcolor_, x + 3, 3);
      } else {
        append(vcolor_, kNaN3, 3);
      }
    }
    if (vpos_.size() / 3 >= options_.batch_size) flush_vertices();
  }

  void texcoord(const char* p, const char* e) {
    double x[3] = {0.0, 0.0, 0.0};
    int n = numbers(p, e, x, 3);
    if (n < 1 || n > 3) {
      fail("a texture coordinate needs 1 to 3 numbers, found " +
           (n > 3 ? std::string("more than 3") : std::to_string(n)));
    }
    if (n == 3 && x[2] != 0.0 && !vtw_warned_) {
      vtw_warned_ = true;
      stats_.warnings.push_back(path_ + ":" + line_at(line_) +
                                ": third texture coordinates (vt u v w) are not kept");
    }
    ++file_texcoords_;
    if (scan_.corner_texcoords) append_float(vt_, x, 2);
  }

  void normal(const char* p, const char* e) {
    double x[3];
    int n = numbers(p, e, x, 3);
    if (n != 3) {
      fail("a normal needs 3 numbers, found " +
           (n > 3 ? std::string("more than 3") : std::to_string(n)));
    }
    ++file_normals_;
    if (scan_.corner_normals) append_float(vn_, x, 3);
  }

  /// Parses an index starting at p (which is not a space); returns the end or null.
  static const char* parse_index(const char* p, const char* e, int64_t& out) {
    bool neg = false;
    if (p < e && *p == '-') {
      neg = true;
      ++p;
    }
    const char* d = p;
    uint64_t v = 0;
    while (p < e && unsigned(*p - '0') < 10) {
      if (p - d >= 18) return nullptr;  // more than 10^18 entries: not a real index
      v = v * 10 + uint64_t(*p - '0');
      ++p;
    }
    if (p == d) return nullptr;
    out = neg ? -int64_t(v) : int64_t(v);
    return p;
  }

  /// Resolves a 1-based or negative index against `count` entries; false if out of range.
  static bool resolve(int64_t index, uint64_t count, uint64_t& out) {
    if (index > 0) {
      if (uint64_t(index) > count) return false;
      out = uint64_t(index) - 1;
    } else {
      if (uint64_t(-index) > count) return false;
      out = count - uint64_t(-index);
    }
    return true;
  }

  /// Skips the face being parsed under `lenient`, or fails with `what`.
  void bad_face(const std::string& what) {
    if (!options_.lenient) fail(what);
    ++stats_.skipped_faces;
    findices_.resize(face_start_);
    if (scan_.corner_texcoords) ctex_.resize(2 * face_start_);
    if (scan_.corner_normals) cnorm_.resize(3 * face_start_);
  }

  static std::string describe(int64_t index) {
    return std::to_string(index) + (index < 0 ? " (relative)" : "");
  }

  void face(const char* p, const char* e) {
    face_start_ = findices_.size();
    bool bad = false;
    std::string bad_what;
    auto malformed = [&](const char* t) {
      const char* te = skip_token(t, e);
      fail("malformed face corner \"" + std::string(t, te) + "\" at column " +
           std::to_string(column(t)));
    };
    while ((p = skip_space(p, e)) < e && *p != '#') {  // a '#' starts a trailing comment
      const char* tok = p;
      int64_t vi = 0, ti = 0, ni = 0;
      bool has_t = false, has_n = false;
      p = parse_index(p, e, vi);
      if (!p) malformed(tok);
      if (p < e && *p == '/') {
        ++p;
        if (p < e && *p != '/' && !is_space(*p)) {
          p = parse_index(p, e, ti);
          if (!p) malformed(tok);
          has_t = true;
        }
        if (p < e && *p == '/') {
          ++p;
          if (p < e && !is_space(*p)) {
            p = parse_index(p, e, ni);
            if (!p) malformed(tok);
            has_n = true;
          }
        }
      }
      if (p < e && !is_space(*p)) malformed(tok);
      if (vi == 0 || (has_t && ti == 0) || (has_n && ni == 0)) {
        fail("index 0 in face corner \"" + std::string(tok, p) + "\" at column " +
             std::to_string(column(tok)) + " (OBJ indices start at 1)");
      }
      if (bad) continue;  // keep checking the syntax of the rest of the line
      uint64_t v = 0;
      if (!resolve(vi, file_vertices_, v)) {
        bad = true;
        bad_what = "face refers to vertex " + describe(vi) + " but only " +
                   std::to_string(file_vertices_) + " vertices are defined so far";
        continue;
      }
      if (!skipped_.empty()) {
        auto it = std::lower_bound(skipped_.begin(), skipped_.end(), v);
        if (it != skipped_.end() && *it == v) {
          bad = true;
          bad_what = "face uses vertex " + std::to_string(v + 1) + ", which was skipped";
          continue;
        }
        v -= uint64_t(it - skipped_.begin());
      }
      findices_.push_back(v);
      if (scan_.corner_texcoords) {
        uint64_t t = 0;
        if (!has_t) {
          append(ctex_, kNaN3, 2);
        } else if (resolve(ti, file_texcoords_, t)) {
          append(ctex_, &vt_[2 * t], 2);
        } else {
          bad = true;
          bad_what = "face refers to texture coordinate " + describe(ti) + " but only " +
                     std::to_string(file_texcoords_) + " are defined so far";
        }
      }
      if (scan_.corner_normals) {
        uint64_t t = 0;
        if (!has_n) {
          append(cnorm_, kNaN3, 3);
        } else if (resolve(ni, file_normals_, t)) {
          append(cnorm_, &vn_[3 * t], 3);
        } else {
          bad = true;
          bad_what = "face refers to normal " + describe(ni) + " but only " +
                     std::to_string(file_normals_) + " are defined so far";
        }
      }
    }
    if (bad) return bad_face(bad_what);
    size_t corners = findices_.size() - face_start_;
    if (corners < 3) {
      return bad_face("a face needs at least 3 vertices, found " + std::to_string(corners));
    }
    foffsets_.push_back(findices_.size());
    if (scan_.usemtl) fmaterial_.push_back(double(material_));
    if (foffsets_.size() - 1 >= options_.batch_size) flush_faces();
  }

  void progress() {
    if (!options_.progress || reader_.lines().size() == 0) return;
    double f = double(reader_.lines().consumed()) / double(reader_.lines().size());
    if (!options_.progress(0.1 + 0.9 * std::min(1.0, f))) throw Cancelled();
  }

  void flush_vertices() {
    size_t n = vpos_.size() / 3;
    if (n == 0) return;
    VertexBatch b;
    b.first = stats_.vertices;
    b.count = n;
    b.positions = vpos_.data();
    if (scan_.colors) b.attributes.push_back(vcolor_.data());
    sink_.vertices(b);
    stats_.vertices += n;
    vpos_.clear();
    vcolor_.clear();
    progress();
  }

  void flush_faces() {
    size_t n = foffsets_.size() - 1;
    if (n == 0) return;
    flush_vertices();  // faces may refer to the pending vertices
    FaceBatch b;
    b.first = stats_.faces;
    b.count = n;
    b.offsets = foffsets_.data();
    b.indices = findices_.data();
    if (scan_.usemtl) b.attributes.push_back(fmaterial_.data());
    if (scan_.corner_texcoords) b.corner_attributes.push_back(ctex_.data());
    if (scan_.corner_normals) b.corner_attributes.push_back(cnorm_.data());
    sink_.faces(b);
    stats_.faces += n;
    foffsets_.assign(1, 0);
    findices_.clear();
    fmaterial_.clear();
    ctex_.clear();
    cnorm_.clear();
    progress();
  }

  const std::string& path_;
  MeshSink& sink_;
  const ReadOptions& options_;
  ObjScan scan_;
  StatementReader reader_;
  std::unordered_map<std::string, size_t> material_index_;
  ReadStats stats_;
  uint64_t line_ = 0;
  const char* stmt_begin_ = nullptr;

  uint64_t file_vertices_ = 0, file_texcoords_ = 0, file_normals_ = 0;
  std::vector<uint64_t> skipped_;  // file indices of skipped vertices, ascending
  std::vector<double> vt_, vn_;    // tables, kept only if faces use them
  int material_ = -1;
  bool w_warned_ = false, vtw_warned_ = false;

  std::vector<double> vpos_, vcolor_;  // pending vertex batch
  std::vector<uint64_t> foffsets_{0}, findices_;
  std::vector<double> fmaterial_, ctex_, cnorm_;  // pending face batch
  size_t face_start_ = 0;
};

// ------------------------------------------------------------------------------------------
// Output.

class OutFile {
 public:
  void open(const std::string& path) {
    path_ = path;
    file_ = std::fopen(path.c_str(), "wb");
    if (!file_) throw IoError(os_error("cannot create", path));
    buf_.resize(kChunk + 256);
  }
  bool is_open() const { return file_ != nullptr; }
  void put(std::string_view s) {
    if (n_ + s.size() > kChunk) flush();
    if (s.size() > kChunk) {
      write(s.data(), s.size());
      return;
    }
    std::memcpy(buf_.data() + n_, s.data(), s.size());
    n_ += s.size();
  }
  void put(char c) {
    if (n_ + 1 > kChunk) flush();
    buf_[n_++] = c;
  }
  /// Writes `v` in the shortest form that parses back exactly; if `float_ok` and `v` is
  /// exactly a float, the shortest form of the float.
  void number(double v, bool float_ok) {
    if (n_ + 64 > kChunk) flush();
    char* p = buf_.data() + n_;
    float f = float(v);
    auto r =
        (float_ok && double(f) == v) ? std::to_chars(p, p + 64, f) : std::to_chars(p, p + 64, v);
    n_ = size_t(r.ptr - buf_.data());
  }
  void integer(uint64_t v) {
    if (n_ + 24 > kChunk) flush();
    char* p = buf_.data() + n_;
    n_ = size_t(std::to_chars(p, p + 24, v).ptr - buf_.data());
  }
  void flush() {
    write(buf_.data(), n_);
    n_ = 0;
  }
  void close() {
    if (!file_) return;
    flush();
    std::FILE* f = file_;
    file_ = nullptr;
    if (std::fclose(f) != 0) throw IoError(os_error("cannot write", path_));
  }
  ~OutFile() {
    if (file_) std::fclose(file_);
  }

 private:
  void write(const char* p, size_t n) {
    if (n && std::fwrite(p, 1, n, file_) != n) throw IoError(os_error("cannot write", path_));
  }
  std::string path_;
  std::FILE* file_ = nullptr;
  std::vector<char> buf_;
  size_t n_ = 0;
};

/// Exact-value key of up to 3 doubles, for sharing vt/vn lines.
struct ValueKey {
  std::array<uint64_t, 3> bits{};
  bool operator==(const ValueKey& o) const { return bits == o.bits; }
};
struct ValueKeyHash {
  size_t operator()(const ValueKey& k) const {
    uint64_t h = k.bits[0] * 0x9E3779B97F4A7C15ull;
    h ^= (h >> 29) ^ (k.bits[1] * 0xBF58476D1CE4E5B9ull);
    h ^= (h >> 31) ^ (k.bits[2] * 0x94D049BB133111EBull);
    return size_t(h ^ (h >> 32));
  }
};
ValueKey value_key(const double* v, int n) {
  ValueKey k;
  for (int i = 0; i < n; ++i) std::memcpy(&k.bits[size_t(i)], &v[i], 8);  // -0 stays apart
  return k;
}

bool has_nan(const double* v, int n) {
  for (int i = 0; i < n; ++i)
    if (std::isnan(v[i])) return true;
  return false;
}

}  // namespace

ReadStats read_obj(const std::string& path, MeshSink& sink, const ReadOptions& options) {
  if (options.batch_size == 0) throw InvalidArgument("read_obj: batch_size must be at least 1");
  ObjScan scan = scan_obj(path, options.progress);
  ObjParser parser(path, sink, options, std::move(scan));
  return parser.run();
}

// ------------------------------------------------------------------------------------------
// ObjWriter

struct ObjWriter::Impl {
  std::string path;
  OutFile out;
  bool begun = false;
  std::vector<std::string> materials;
  std::vector<std::string> dropped;

  // Vertex attributes written: index in the batch, or -1.
  int color = -1, vnormal = -1, vtexcoord = -1;
  int vtexcoord_comps = 2;
  bool color_float = false, vnormal_float = false, vtexcoord_float = false;
  std::vector<bool> vertex_has_vn, vertex_has_vt;  // when vertex normals/texcoords are written

  // Corner and face attributes written.
  int ctexcoord = -1, cnormal = -1, material = -1;
  int ctexcoord_comps = 2;
  bool ctexcoord_float = false, cnormal_float = false;
  std::unordered_map<ValueKey, uint64_t, ValueKeyHash> vt_shared, vn_shared;
  std::vector<uint64_t> corner_vt, corner_vn;  // 1-based, 0 = none

  uint64_t vertices_written = 0, vt_count = 0, vn_count = 0;
  int64_t current_material = -1;

  void vector_line(const char* tag, const double* v, int n, bool float_ok) {
    out.put(tag);
    for (int i = 0; i < n; ++i) {
      out.put(' ');
      out.number(v[i], float_ok);
    }
    out.put('\n');
  }
};

ObjWriter::ObjWriter(const std::string& path) : impl_(std::make_unique<Impl>()) {
  impl_->path = path;
}

ObjWriter::~ObjWriter() = default;

std::vector<std::string> ObjWriter::dropped_attributes() const {
  return impl_->dropped;
}

void ObjWriter::begin(const StreamHeader& header) {
  Impl& m = *impl_;
  if (m.begun) throw InvalidArgument("ObjWriter: begin() called twice");
  m.begun = true;
  const FileMetadata& md = header.metadata;
  m.materials = md.materials;

  auto is_float = [](const AttributeSpec& a) { return a.file_type == ScalarType::Float32; };
  bool corner_texcoord = false, corner_normal = false;
  for (size_t i = 0; i < md.corner_attributes.size(); ++i) {
    const AttributeSpec& a = md.corner_attributes[i];
    if (a.name == "texcoord" && (a.components == 2 || a.components == 3) && m.ctexcoord < 0) {
      m.ctexcoord = int(i);
      m.ctexcoord_comps = a.components;
      m.ctexcoord_float = is_float(a);
      corner_texcoord = true;
    } else if (a.name == "normal" && a.components == 3 && m.cnormal < 0) {
      m.cnormal = int(i);
      m.cnormal_float = is_float(a);
      corner_normal = true;
    }
  }
  for (size_t i = 0; i < md.vertex_attributes.size(); ++i) {
    const AttributeSpec& a = md.vertex_attributes[i];
    if (a.name == "color" && a.components == 3 && m.color < 0) {
      m.color = int(i);
      m.color_float = is_float(a);
    } else if (a.name == "normal" && a.components == 3 && m.vnormal < 0 && !corner_normal) {
      m.vnormal = int(i);
      m.vnormal_float = is_float(a);
    } else if (a.name == "texcoord" && (a.components == 2 || a.components == 3) &&
               m.vtexcoord < 0 && !corner_texcoord) {
      m.vtexcoord = int(i);
      m.vtexcoord_comps = a.components;
      m.vtexcoord_float = is_float(a);
    } else {
      m.dropped.push_back("vertex:" + a.name);
    }
  }
  for (size_t i = 0; i < md.face_attributes.size(); ++i) {
    const AttributeSpec& a = md.face_attributes[i];
    if (a.name == "material" && a.components == 1 && m.material < 0) {
      m.material = int(i);
    } else {
      m.dropped.push_back("face:" + a.name);
    }
  }
  for (size_t i = 0; i < md.corner_attributes.size(); ++i) {
    if (int(i) != m.ctexcoord && int(i) != m.cnormal)
      m.dropped.push_back("corner:" + md.corner_attributes[i].name);
  }

  m.out.open(m.path);
  for (const std::string& c : md.comments) {
    std::string line = c;
    std::replace(line.begin(), line.end(), '\n', ' ');
    std::replace(line.begin(), line.end(), '\r', ' ');
    m.out.put(line.empty() ? "#" : "# ");
    m.out.put(line);
    m.out.put('\n');
  }
  for (const std::string& lib : md.mtllibs) {
    m.out.put("mtllib ");
    m.out.put(lib);
    m.out.put('\n');
  }
}

void ObjWriter::vertices(const VertexBatch& b) {
  Impl& m = *impl_;
  if (!m.begun) throw InvalidArgument("ObjWriter: vertices() before begin()");
  if (b.first != m.vertices_written) {
    throw InvalidArgument("ObjWriter: vertex batch starts at " + std::to_string(b.first) +
                          ", expected " + std::to_string(m.vertices_written));
  }
  const double* color = m.color >= 0 ? b.attributes.at(size_t(m.color)) : nullptr;
  const double* vn = m.vnormal >= 0 ? b.attributes.at(size_t(m.vnormal)) : nullptr;
  const double* vt = m.vtexcoord >= 0 ? b.attributes.at(size_t(m.vtexcoord)) : nullptr;
  static const double kZero[3] = {0.0, 0.0, 0.0};
  for (size_t i = 0; i < b.count; ++i) {
    m.out.put("v ");
    const double* p = b.positions + 3 * i;
    m.out.number(p[0], false);
    m.out.put(' ');
    m.out.number(p[1], false);
    m.out.put(' ');
    m.out.number(p[2], false);
    if (color && !has_nan(color + 3 * i, 3)) {
      for (int k = 0; k < 3; ++k) {
        m.out.put(' ');
        m.out.number(color[3 * i + size_t(k)], m.color_float);
      }
    }
    m.out.put('\n');
    if (vn) {
      bool ok = !has_nan(vn + 3 * i, 3);
      m.vector_line("vn", ok ? vn + 3 * i : kZero, 3, m.vnormal_float);
      m.vertex_has_vn.push_back(ok);
    }
    if (vt) {
      int c = m.vtexcoord_comps;
      bool ok = !has_nan(vt + size_t(c) * i, c);
      m.vector_line("vt", ok ? vt + size_t(c) * i : kZero, c, m.vtexcoord_float);
      m.vertex_has_vt.push_back(ok);
    }
  }
  m.vertices_written += b.count;
}

void ObjWriter::faces(const FaceBatch& b) {
  Impl& m = *impl_;
  if (!m.begun) throw InvalidArgument("ObjWriter: faces() before begin()");
  size_t corners = size_t(b.offsets[b.count]);

  // The batch's vt and vn lines first, equal values shared within the batch.
  auto shared_lines = [&](int attr, int comps, bool float_ok, const char* tag,
                          std::unordered_map<ValueKey, uint64_t, ValueKeyHash>& shared,
                          std::vector<uint64_t>& index, uint64_t& count) {
    index.assign(corners, 0);
    if (attr < 0) return;
    const double* v = b.corner_attributes.at(size_t(attr));
    shared.clear();
    for (size_t c = 0; c < corners; ++c) {
      const double* x = v + size_t(comps) * c;
      if (has_nan(x, comps)) continue;
      auto [it, added] = shared.emplace(value_key(x, comps), count + 1);
      if (added) {
        ++count;
        m.vector_line(tag, x, comps, float_ok);
      }
      index[c] = it->second;
    }
  };
  shared_lines(m.ctexcoord, m.ctexcoord_comps, m.ctexcoord_float, "vt", m.vt_shared, m.corner_vt,
               m.vt_count);
  shared_lines(m.cnormal, 3, m.cnormal_float, "vn", m.vn_shared, m.corner_vn, m.vn_count);

  const double* material = m.material >= 0 ? b.attributes.at(size_t(m.material)) : nullptr;
  for (size_t f = 0; f < b.count; ++f) {
    if (material) {
      double x = material[f];
      int64_t mat = std::isnan(x) ? -1 : int64_t(x);
      if (mat >= 0 && mat != m.current_material) {
        m.current_material = mat;
        m.out.put("usemtl ");
        if (size_t(mat) < m.materials.size()) {
          m.out.put(m.materials[size_t(mat)]);
        } else {
          m.out.put("material_");
          m.out.integer(uint64_t(mat));
        }
        m.out.put('\n');
      }
    }
    m.out.put('f');
    for (uint64_t c = b.offsets[f]; c < b.offsets[f + 1]; ++c) {
      uint64_t v = b.indices[c];
      if (v >= m.vertices_written) {
        throw InvalidArgument("ObjWriter: face " + std::to_string(b.first + f) +
                              " refers to vertex " + std::to_string(v) + " but only " +
                              std::to_string(m.vertices_written) + " were delivered");
      }
      uint64_t t = m.vtexcoord >= 0 ? (m.vertex_has_vt[v] ? v + 1 : 0) : m.corner_vt[c];
      uint64_t n = m.vnormal >= 0 ? (m.vertex_has_vn[v] ? v + 1 : 0) : m.corner_vn[c];
      m.out.put(' ');
      m.out.integer(v + 1);
      if (t || n) {
        m.out.put('/');
        if (t) m.out.integer(t);
        if (n) {
          m.out.put('/');
          m.out.integer(n);
        }
      }
    }
    m.out.put('\n');
  }
}

void ObjWriter::end(const ReadStats&) {
  Impl& m = *impl_;
  if (!m.begun) throw InvalidArgument("ObjWriter: end() before begin()");
  m.out.close();
}

}  // namespace meshpipe
