// STL reading and writing.
//
// Format reference: 3D Systems, Inc., "StereoLithography Interface Specification", 1988.
// Binary triangles are read in chunks of 64Ki records with fread; ascii files line by line from
// 4 MiB buffered reads, numbers parsed with std::from_chars; no iostreams.
#include "ooc/io/stl_io.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <new>
#include <string_view>

#include "core/error.h"

namespace meshpipe {
namespace {

constexpr size_t kHeaderSize = 80;
constexpr size_t kRecordSize = 50;
// Binary triangles and ascii bytes read at a time. The fuzz build reads little at a time, so
// that inputs of a few kilobytes cross buffer boundaries and a read of one costs no 3-4 MiB of
// fresh pages.
#ifdef MESHPIPE_FUZZ_BUFFERS
constexpr size_t kChunkRecords = 16;
constexpr size_t kChunk = 64;
#else
constexpr size_t kChunkRecords = size_t(1) << 16;
constexpr size_t kChunk = size_t(4) << 20;
#endif

std::string os_error(const std::string& what, const std::string& path) {
  return what + " " + path + ": " + std::strerror(errno);
}

inline uint32_t load_u32(const unsigned char* p) {
  return uint32_t(p[0]) | uint32_t(p[1]) << 8 | uint32_t(p[2]) << 16 | uint32_t(p[3]) << 24;
}
inline void store_u32(unsigned char* p, uint32_t v) {
  p[0] = uint8_t(v);
  p[1] = uint8_t(v >> 8);
  p[2] = uint8_t(v >> 16);
  p[3] = uint8_t(v >> 24);
}
inline float bits_to_float(uint32_t u) {
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}
inline uint32_t float_to_bits(float f) {
  uint32_t u;
  std::memcpy(&u, &f, 4);
  return u;
}
inline bool finite_bits(uint32_t u) {
  return (u & 0x7F800000u) != 0x7F800000u;
}

class File {
 public:
  File(const std::string& path, const char* mode) : path_(path) {
    f_ = std::fopen(path.c_str(), mode);
    if (!f_) throw IoError(os_error(*mode == 'r' ? "cannot open" : "cannot create", path));
  }
  ~File() {
    if (f_) std::fclose(f_);
  }
  File(const File&) = delete;
  File& operator=(const File&) = delete;
  uint64_t size() {
    uint64_t size = 0;
    if (std::fseek(f_, 0, SEEK_END) == 0) {
      long s = std::ftell(f_);
      if (s > 0) size = uint64_t(s);
    }
    seek(0);
    return size;
  }
  void seek(uint64_t offset) {
    if (std::fseek(f_, long(offset), SEEK_SET) != 0)
      throw IoError(os_error("cannot seek in", path_));
  }
  /// Reads up to n bytes; returns how many (less only at the end of the file).
  size_t read(void* p, size_t n) {
    size_t got = std::fread(p, 1, n, f_);
    if (got < n && std::ferror(f_)) throw IoError(os_error("cannot read", path_));
    return got;
  }
  void write(const void* p, size_t n) {
    if (n && std::fwrite(p, 1, n, f_) != n) throw IoError(os_error("cannot write", path_));
  }
  void close() {
    std::FILE* f = f_;
    f_ = nullptr;
    if (f && std::fclose(f) != 0) throw IoError(os_error("cannot write", path_));
  }

 private:
  std::string path_;
  std::FILE* f_ = nullptr;
};

inline bool is_space(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' || c == '\v';
}

// ------------------------------------------------------------------------------------------
// Welding: open addressing on the three coordinate bit patterns.

class WeldMap {
 public:
  /// Index of the vertex at `k` (3 float bit patterns); if new, it gets `next` and `added`.
  uint64_t find_or_add(const uint32_t* k, uint64_t next, bool& added) {
    if ((used_ + 1) * 2 > size_) grow();
    size_t i = hash(k) & mask_;
    for (;;) {
      Slot& s = slots_[i];
      if (s.id == 0) {
        if (next >= 0xFFFFFFFEull) {
          throw InvalidArgument(
              "read_stl: more than 4294967294 distinct vertices to weld; read with weld_stl off");
        }
        s = Slot{k[0], k[1], k[2], uint32_t(next + 1)};
        ++used_;
        added = true;
        return next;
      }
      if (s.x == k[0] && s.y == k[1] && s.z == k[2]) {
        added = false;
        return s.id - 1;
      }
      i = (i + 1) & mask_;
    }
  }

  /// Hints that `k` will be looked up soon (the table is far bigger than the caches).
  void prefetch(const uint32_t* k) const {
    if (size_) __builtin_prefetch(&slots_[hash(k) & mask_]);
  }

  /// Makes room for `n` vertices without growing.
  void reserve(uint64_t n) {
    size_t want = size_t(1) << 16;
    while (want < 2 * n && want < (size_t(1) << 40)) want *= 2;
    if (want > size_) rehash(want);
  }

 private:
  struct Slot {
    uint32_t x, y, z, id;  // id = vertex index + 1, 0 = empty
  };
  static size_t hash(const uint32_t* k) {
    uint64_t h = (uint64_t(k[0]) << 32 | k[1]) * 0x9E3779B97F4A7C15ull;
    h ^= (uint64_t(k[2]) + 0x632BE59BD9B4E019ull) * 0xC2B2AE3D27D4EB4Full;
    h ^= h >> 29;
    h *= 0xBF58476D1CE4E5B9ull;
    return size_t(h ^ (h >> 32));
  }
  struct Free {
    void operator()(Slot* p) const { std::free(p); }
  };
  void grow() { rehash(size_ ? size_ * 2 : size_t(1) << 16); }
  void rehash(size_t size) {
    // calloc: the zero pages of a big table are not touched before they are used.
    std::unique_ptr<Slot[], Free> slots(static_cast<Slot*>(std::calloc(size, sizeof(Slot))));
    if (!slots) throw std::bad_alloc();
    std::swap(slots, slots_);
    size_t old_size = size_;
    size_ = size;
    mask_ = size - 1;
    for (size_t j = 0; j < old_size; ++j) {
      const Slot& s = slots[j];
      if (s.id == 0) continue;
      const uint32_t k[3] = {s.x, s.y, s.z};
      size_t i = hash(k) & mask_;
      while (slots_[i].id != 0) i = (i + 1) & mask_;
      slots_[i] = s;
    }
  }
  std::unique_ptr<Slot[], Free> slots_;
  size_t size_ = 0, mask_ = 0, used_ = 0;
};

// ------------------------------------------------------------------------------------------
// Triangles to stream: welding, batching, progress.

class TriangleStream {
 public:
  TriangleStream(MeshSink& sink, const ReadOptions& options, ReadStats& stats, bool attributes)
      : sink_(sink), options_(options), stats_(stats), attributes_(attributes) {
    offsets_.push_back(0);
  }

  /// Expect about `n` distinct vertices (sizes the welding table).
  void expect_vertices(uint64_t n) {
    if (options_.weld_stl) weld_.reserve(n);
  }
  /// Hints that the triangle with the 9 float bit patterns `p` comes soon.
  void prefetch(const uint32_t* p) const {
    if (!options_.weld_stl) return;
    for (int c = 0; c < 3; ++c) weld_.prefetch(p + 3 * c);
  }

  /// `fraction` is the progress reported after each batch (fraction of the work done).
  void set_fraction(double fraction) { fraction_ = fraction; }

  /// Adds a triangle whose corners are known to be finite; `p` holds 9 float bit patterns.
  void add(const uint32_t* p, const float* normal, uint16_t attribute) {
    for (int c = 0; c < 3; ++c) {
      const uint32_t* k = p + 3 * c;
      uint64_t index;
      bool added = true;
      if (options_.weld_stl) {
        index = weld_.find_or_add(k, next_vertex_, added);
      } else {
        index = next_vertex_;
      }
      if (added) {
        ++next_vertex_;
        for (int i = 0; i < 3; ++i) positions_.push_back(double(bits_to_float(k[i])));
        if (positions_.size() / 3 >= options_.batch_size) flush_vertices();
      }
      indices_.push_back(index);
    }
    offsets_.push_back(indices_.size());
    for (int i = 0; i < 3; ++i) normals_.push_back(double(normal[i]));
    if (attributes_) attrs_.push_back(double(attribute));
    if (offsets_.size() - 1 >= options_.batch_size) flush_faces();
  }

  void finish() {
    flush_faces();
    flush_vertices();
  }

 private:
  void progress() {
    if (options_.progress && !options_.progress(fraction_)) throw Cancelled();
  }
  void flush_vertices() {
    size_t n = positions_.size() / 3;
    if (n == 0) return;
    VertexBatch b;
    b.first = stats_.vertices;
    b.count = n;
    b.positions = positions_.data();
    sink_.vertices(b);
    stats_.vertices += n;
    positions_.clear();
    progress();
  }
  void flush_faces() {
    size_t n = offsets_.size() - 1;
    if (n == 0) return;
    flush_vertices();  // the faces may use vertices still pending
    FaceBatch b;
    b.first = stats_.faces;
    b.count = n;
    b.offsets = offsets_.data();
    b.indices = indices_.data();
    b.attributes.push_back(normals_.data());
    if (attributes_) b.attributes.push_back(attrs_.data());
    sink_.faces(b);
    stats_.faces += n;
    offsets_.assign(1, 0);
    indices_.clear();
    normals_.clear();
    attrs_.clear();
    progress();
  }

  MeshSink& sink_;
  const ReadOptions& options_;
  ReadStats& stats_;
  bool attributes_;
  double fraction_ = 0.0;
  WeldMap weld_;
  uint64_t next_vertex_ = 0;
  std::vector<double> positions_;
  std::vector<uint64_t> offsets_, indices_;
  std::vector<double> normals_, attrs_;
};

StreamHeader stl_header(const std::string& path, const char* format, std::string name,
                        bool attributes) {
  StreamHeader h;
  h.source = path;
  h.precision = Precision::Float32;
  h.metadata.source_format = format;
  h.metadata.stl_header = std::move(name);
  h.metadata.face_attributes.push_back({"normal", 3, ScalarType::Float32, {"nx", "ny", "nz"}});
  if (attributes) {
    h.metadata.face_attributes.push_back(
        {"stl_attribute", 1, ScalarType::UInt16, {"attribute_byte_count"}});
  }
  return h;
}

// ------------------------------------------------------------------------------------------
// Binary.

ReadStats read_binary(const std::string& path, File& file, uint64_t size, MeshSink& sink,
                      const ReadOptions& options) {
  ReadStats stats;
  unsigned char head[84];
  if (size < 84 || file.read(head, 84) != 84) {
    std::string what = "too short for a binary STL (84 bytes of header and count needed, ";
    throw FormatError(path, byte_at(size), what + "the file has " + std::to_string(size) + ")");
  }
  uint64_t announced = load_u32(head + kHeaderSize);
  uint64_t expected = 84 + kRecordSize * announced;
  uint64_t complete = std::min<uint64_t>(announced, (size - 84) / kRecordSize);
  if (expected != size) {
    bool truncated = size < expected;
    std::string what;
    std::string where = byte_at(84 + kRecordSize * complete);
    if (truncated) {
      what = "truncated binary STL: the header announces " + std::to_string(announced) +
             " triangles (" + std::to_string(expected) + " bytes) but the file has " +
             std::to_string(size) + " bytes";
    } else {
      what = "binary STL with " + std::to_string(size - expected) +
             " bytes after the last of the " + std::to_string(announced) +
             " triangles the header announces";
    }
    if (std::memcmp(head, "solid", 5) == 0) what += " (it starts with \"solid\" but is not text)";
    if (!options.lenient) throw FormatError(path, where, what);
    stats.warnings.push_back(path + ":" + where + ": " + what +
                             (truncated ? "; the complete triangles were read" : "; ignored"));
    stats.skipped_faces += announced - complete;
  }

  std::vector<unsigned char> buf(kChunkRecords * kRecordSize);
  auto for_chunks = [&](auto&& body) {
    file.seek(84);
    for (uint64_t done = 0; done < complete;) {
      size_t n = size_t(std::min<uint64_t>(kChunkRecords, complete - done));
      size_t got = file.read(buf.data(), n * kRecordSize);
      if (got != n * kRecordSize) {
        throw FormatError(path, byte_at(84 + kRecordSize * done + got),
                          "the file ended early (it changed while being read?)");
      }
      if (!body(done, n)) return;
      done += n;
    }
  };

  // First pass over the attribute byte counts only: are there any?
  bool attributes = false;
  for_chunks([&](uint64_t, size_t n) {
    for (size_t i = 0; i < n; ++i) {
      const unsigned char* r = buf.data() + i * kRecordSize;
      if (r[48] | r[49]) {
        attributes = true;
        return false;
      }
    }
    return true;
  });

  std::string name(reinterpret_cast<const char*>(head), kHeaderSize);
  name.erase(name.find_last_not_of('\0') + 1);  // all NULs: npos + 1 == 0
  StreamHeader header = stl_header(path, "stl-binary", std::move(name), attributes);
  if (!options.lenient) {
    header.face_count = announced;
    if (!options.weld_stl) header.vertex_count = 3 * announced;
  }
  sink.begin(header);

  TriangleStream tris(sink, options, stats, attributes);
  tris.expect_vertices(complete / 2);  // a closed triangle mesh has about half as many vertices
  constexpr size_t kAhead = 8;         // triangles to prefetch welding slots for
  for_chunks([&](uint64_t done, size_t n) {
    for (size_t i = 0; i < n; ++i) {
      tris.set_fraction(double(done + i + 1) / double(complete));
      const unsigned char* r = buf.data() + i * kRecordSize;
      uint32_t p[9];
      if (i + kAhead < n) {
        for (int k = 0; k < 9; ++k) p[k] = load_u32(r + kAhead * kRecordSize + 12 + 4 * k);
        tris.prefetch(p);
      }
      int bad = 0;
      for (int k = 0; k < 9; ++k) p[k] = load_u32(r + 12 + 4 * k);
      for (int c = 0; c < 3; ++c) {
        bad += !(finite_bits(p[3 * c]) && finite_bits(p[3 * c + 1]) && finite_bits(p[3 * c + 2]));
      }
      if (bad) {
        if (!options.lenient) {
          throw FormatError(
              path, byte_at(84 + kRecordSize * (done + i)),
              "triangle " + std::to_string(done + i) + " has a NaN or infinite vertex coordinate");
        }
        ++stats.skipped_faces;
        stats.skipped_vertices += uint64_t(bad);
        continue;
      }
      float normal[3];
      for (int k = 0; k < 3; ++k) normal[k] = bits_to_float(load_u32(r + 4 * k));
      tris.add(p, normal, uint16_t(r[48] | r[49] << 8));
    }
    return true;
  });
  tris.finish();
  stats.bytes = size;
  if (options.progress && !options.progress(1.0)) throw Cancelled();
  sink.end(stats);
  return stats;
}

// ------------------------------------------------------------------------------------------
// Ascii: a token stream over buffered lines.

class Tokens {
 public:
  Tokens(const std::string& path, File& file, uint64_t size)
      : path_(path), file_(file), size_(size), buf_(kChunk) {}

  /// Next token, or false at the end of the file.
  bool next(std::string_view& tok) {
    for (;;) {
      while (p_ < e_ && is_space(*p_)) ++p_;
      if (p_ < e_) {
        const char* t = p_;
        while (p_ < e_ && !is_space(*p_)) ++p_;
        tok = std::string_view(t, size_t(p_ - t));
        return true;
      }
      if (!next_line()) return false;
    }
  }
  /// The rest of the current line, trimmed.
  std::string_view rest_of_line() {
    while (p_ < e_ && is_space(*p_)) ++p_;
    const char* e = e_;
    while (e > p_ && is_space(e[-1])) --e;
    std::string_view r(p_, size_t(e - p_));
    p_ = e_;
    return r;
  }
  uint64_t line() const { return line_; }
  size_t column(std::string_view tok) const { return size_t(tok.data() - line_begin_) + 1; }
  double fraction() const { return size_ ? double(base_ + pos_) / double(size_) : 1.0; }

 private:
  bool next_line() {
    for (;;) {
      const char* b = buf_.data() + pos_;
      const void* nl = std::memchr(b, '\n', end_ - pos_);
      if (nl || (eof_ && pos_ < end_)) {
        const char* e = nl ? static_cast<const char*>(nl) : buf_.data() + end_;
        pos_ = size_t(e - buf_.data()) + (nl ? 1 : 0);
        ++line_;
        line_begin_ = p_ = b;
        e_ = e;
        return true;
      }
      if (eof_) return false;
      size_t rest = end_ - pos_;
      if (rest == buf_.size()) buf_.resize(buf_.size() * 2);
      std::memmove(buf_.data(), buf_.data() + pos_, rest);
      base_ += pos_;
      pos_ = 0;
      end_ = rest;
      size_t got = file_.read(buf_.data() + end_, buf_.size() - end_);
      if (got == 0) eof_ = true;
      end_ += got;
    }
  }

  const std::string& path_;
  File& file_;
  uint64_t size_;
  std::vector<char> buf_;
  size_t pos_ = 0, end_ = 0;
  uint64_t base_ = 0, line_ = 0;
  bool eof_ = false;
  const char* p_ = nullptr;
  const char* e_ = nullptr;
  const char* line_begin_ = nullptr;
};

bool iequals(std::string_view a, const char* b) {
  size_t n = std::strlen(b);
  if (a.size() != n) return false;
  for (size_t i = 0; i < n; ++i) {
    char c = a[i];
    if (c >= 'A' && c <= 'Z') c = char(c - 'A' + 'a');
    if (c != b[i]) return false;
  }
  return true;
}

class AsciiParser {
 public:
  AsciiParser(const std::string& path, File& file, uint64_t size, MeshSink& sink,
              const ReadOptions& options)
      : path_(path), tokens_(path, file, size), sink_(sink), options_(options) {}

  ReadStats run(uint64_t size) {
    std::string_view tok;
    if (!tokens_.next(tok) || !iequals(tok, "solid")) expected("\"solid\"", tok, false);
    StreamHeader header =
        stl_header(path_, "stl-ascii", std::string(tokens_.rest_of_line()), false);
    sink_.begin(header);
    TriangleStream tris(sink_, options_, stats_, false);

    bool in_solid = true;
    for (;;) {
      tris.set_fraction(tokens_.fraction());
      if (!tokens_.next(tok)) {
        if (in_solid) {
          std::string what = "missing \"endsolid\" at the end of the file";
          if (!options_.lenient) fail(what);
          stats_.warnings.push_back(path_ + ":" + line_at(tokens_.line()) + ": " + what);
        }
        break;
      }
      if (!in_solid) {
        if (!iequals(tok, "solid")) expected("\"solid\" or the end of the file", tok, true);
        tokens_.rest_of_line();  // later solids' names are not kept
        in_solid = true;
        continue;
      }
      if (iequals(tok, "endsolid")) {
        tokens_.rest_of_line();
        in_solid = false;
        continue;
      }
      if (!iequals(tok, "facet")) expected("\"facet\" or \"endsolid\"", tok, true);
      uint64_t facet_line = tokens_.line();
      keyword("normal");
      float normal[3];
      for (float& x : normal) x = number();
      keyword("outer");
      keyword("loop");
      uint32_t p[9];
      int n = 0, bad = 0;
      for (;;) {
        if (!tokens_.next(tok)) expected("\"vertex\" or \"endloop\"", tok, false);
        if (iequals(tok, "endloop")) break;
        if (!iequals(tok, "vertex")) expected("\"vertex\" or \"endloop\"", tok, true);
        uint32_t v[3];
        for (uint32_t& x : v) x = float_to_bits(number());
        bad += !(finite_bits(v[0]) && finite_bits(v[1]) && finite_bits(v[2]));
        if (n < 3) std::copy(v, v + 3, p + 3 * n);
        ++n;
      }
      keyword("endfacet");
      if (n != 3) {
        if (!options_.lenient) {
          throw FormatError(path_, line_at(facet_line),
                            "facet with " + std::to_string(n) + " vertices (3 needed)");
        }
        ++stats_.skipped_faces;
        continue;
      }
      if (bad) {
        if (!options_.lenient) {
          throw FormatError(path_, line_at(facet_line),
                            "facet with a NaN or infinite vertex coordinate");
        }
        ++stats_.skipped_faces;
        stats_.skipped_vertices += uint64_t(bad);
        continue;
      }
      tris.add(p, normal, 0);
    }
    tris.finish();
    stats_.bytes = size;
    if (options_.progress && !options_.progress(1.0)) throw Cancelled();
    sink_.end(stats_);
    return stats_;
  }

 private:
  [[noreturn]] void fail(const std::string& what) const {
    throw FormatError(path_, line_at(tokens_.line()), what);
  }
  [[noreturn]] void expected(const std::string& what, std::string_view tok, bool found) const {
    if (!found) fail("expected " + what + ", found the end of the file");
    fail("expected " + what + ", found \"" + std::string(tok) + "\" at column " +
         std::to_string(tokens_.column(tok)));
  }
  void keyword(const char* k) {
    std::string_view tok;
    bool found = tokens_.next(tok);
    if (!found || !iequals(tok, k)) expected(std::string("\"") + k + "\"", tok, found);
  }
  float number() {
    std::string_view tok;
    if (!tokens_.next(tok)) expected("a number", tok, false);
    const char* b = tok.data();
    const char* e = b + tok.size();
    if (*b == '+' && e - b > 1 && b[1] != '-' && b[1] != '+') ++b;  // from_chars takes no '+'
    float x = 0.0f;
    auto r = std::from_chars(b, e, x);
    if (r.ec == std::errc::result_out_of_range && r.ptr == e) {
      double d = 0.0;
      auto rd = std::from_chars(b, e, d);
      if (rd.ec == std::errc() && std::fabs(d) < 1.0) return float(d);  // underflow
      fail("number out of the float range \"" + std::string(tok) + "\" at column " +
           std::to_string(tokens_.column(tok)));
    }
    if (r.ec != std::errc() || r.ptr != e) {
      fail("malformed number \"" + std::string(tok) + "\" at column " +
           std::to_string(tokens_.column(tok)));
    }
    return x;
  }

  const std::string& path_;
  Tokens tokens_;
  MeshSink& sink_;
  const ReadOptions& options_;
  ReadStats stats_;
};

/// True if the bytes look like ascii STL: no NUL or control bytes other than white space.
bool looks_like_text(const unsigned char* p, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    unsigned char c = p[i];
    if (c < 0x20 && !is_space(char(c))) return false;
    if (c == 0x7F) return false;
  }
  return true;
}

// ------------------------------------------------------------------------------------------
// Writing helpers.

class Buffer {
 public:
  explicit Buffer(File& f) : f_(f) { buf_.resize(kChunk + 256); }
  char* reserve(size_t n) {
    if (n_ + n > buf_.size()) flush();
    return buf_.data() + n_;
  }
  void commit(char* end) { n_ = size_t(end - buf_.data()); }
  void put(std::string_view s) {
    if (s.size() > kChunk) {
      flush();
      f_.write(s.data(), s.size());
      return;
    }
    char* p = reserve(s.size());
    std::memcpy(p, s.data(), s.size());
    commit(p + s.size());
  }
  void flush() {
    f_.write(buf_.data(), n_);
    n_ = 0;
  }

 private:
  File& f_;
  std::vector<char> buf_;
  size_t n_ = 0;
};

}  // namespace

ReadStats read_stl(const std::string& path, MeshSink& sink, const ReadOptions& options) {
  if (options.batch_size == 0) throw InvalidArgument("read_stl: batch_size must be at least 1");
  File file(path, "rb");
  uint64_t size = file.size();
  unsigned char head[512];
  size_t n = file.read(head, sizeof head);
  file.seek(0);
  size_t i = 0;
  while (i < n && is_space(char(head[i]))) ++i;
  bool solid = n - i >= 5 &&
               iequals(std::string_view(reinterpret_cast<char*>(head + i), 5), "solid") &&
               (n - i == 5 || is_space(char(head[i + 5])));
  if (solid && looks_like_text(head, n)) {
    AsciiParser parser(path, file, size, sink, options);
    return parser.run(size);
  }
  return read_binary(path, file, size, sink, options);
}

// ------------------------------------------------------------------------------------------
// StlWriter

struct StlWriter::Impl {
  std::string path;
  StlWriteOptions options;
  std::unique_ptr<File> file;
  std::unique_ptr<Buffer> out;
  bool begun = false;
  std::string name;
  int normal = -1, attribute = -1;
  std::vector<std::string> dropped;
  std::vector<float> positions;  // 3 per delivered vertex
  uint64_t triangles = 0, triangulated = 0, skipped = 0;

  void triangle(const float* a, const float* b, const float* c, const double* n, uint16_t attr) {
    float normal[3];
    if (n) {
      for (int i = 0; i < 3; ++i) normal[i] = float(n[i]);
    } else {
      double u[3], v[3];
      for (int i = 0; i < 3; ++i) {
        u[i] = double(b[i]) - double(a[i]);
        v[i] = double(c[i]) - double(a[i]);
      }
      double x = u[1] * v[2] - u[2] * v[1];
      double y = u[2] * v[0] - u[0] * v[2];
      double z = u[0] * v[1] - u[1] * v[0];
      double len = std::sqrt(x * x + y * y + z * z);
      if (len > 0.0 && std::isfinite(len)) {
        normal[0] = float(x / len) + 0.0f;  // + 0 turns -0 into 0
        normal[1] = float(y / len) + 0.0f;
        normal[2] = float(z / len) + 0.0f;
      } else {
        normal[0] = normal[1] = normal[2] = 0.0f;
      }
    }
    if (options.binary) {
      if (triangles == 0xFFFFFFFFull) {
        throw InvalidArgument("StlWriter: more than 4294967295 triangles do not fit in " + path +
                              " (binary STL counts them in 32 bits)");
      }
      unsigned char* r = reinterpret_cast<unsigned char*>(out->reserve(kRecordSize));
      const float* v[4] = {normal, a, b, c};
      for (int k = 0; k < 4; ++k) {
        for (int i = 0; i < 3; ++i) store_u32(r + 12 * k + 4 * i, float_to_bits(v[k][i]));
      }
      r[48] = uint8_t(attr);
      r[49] = uint8_t(attr >> 8);
      out->commit(reinterpret_cast<char*>(r + kRecordSize));
    } else {
      char* p = out->reserve(512);
      char* e = p + 512;
      auto put = [&](const char* s) {
        size_t len = std::strlen(s);
        std::memcpy(p, s, len);
        p += len;
      };
      auto vec = [&](const float* x) {
        for (int i = 0; i < 3; ++i) {
          *p++ = ' ';
          p = std::to_chars(p, e, x[i], std::chars_format::scientific).ptr;
        }
        *p++ = '\n';
      };
      put("  facet normal");
      vec(normal);
      put("    outer loop\n");
      for (const float* x : {a, b, c}) {
        put("      vertex");
        vec(x);
      }
      put("    endloop\n  endfacet\n");
      out->commit(p);
    }
    ++triangles;
  }
};

StlWriter::StlWriter(const std::string& path, const StlWriteOptions& options)
    : impl_(std::make_unique<Impl>()) {
  impl_->path = path;
  impl_->options = options;
}

StlWriter::~StlWriter() = default;

uint64_t StlWriter::triangles_written() const {
  return impl_->triangles;
}
uint64_t StlWriter::triangulated_faces() const {
  return impl_->triangulated;
}
uint64_t StlWriter::skipped_faces() const {
  return impl_->skipped;
}
std::vector<std::string> StlWriter::dropped_attributes() const {
  return impl_->dropped;
}

void StlWriter::begin(const StreamHeader& header) {
  Impl& m = *impl_;
  if (m.begun) throw InvalidArgument("StlWriter: begin() called twice");
  m.begun = true;
  const FileMetadata& md = header.metadata;
  for (const AttributeSpec& a : md.vertex_attributes) m.dropped.push_back("vertex:" + a.name);
  for (size_t i = 0; i < md.face_attributes.size(); ++i) {
    const AttributeSpec& a = md.face_attributes[i];
    if (a.name == "normal" && a.components == 3 && m.normal < 0) {
      m.normal = int(i);
    } else if (a.name == "stl_attribute" && a.components == 1 && m.attribute < 0 &&
               m.options.binary) {
      m.attribute = int(i);
    } else {
      m.dropped.push_back("face:" + a.name);
    }
  }
  for (const AttributeSpec& a : md.corner_attributes) m.dropped.push_back("corner:" + a.name);

  if (header.vertex_count && *header.vertex_count < (uint64_t(1) << 40))
    m.positions.reserve(size_t(3 * *header.vertex_count));
  m.file = std::make_unique<File>(m.path, "wb");
  m.out = std::make_unique<Buffer>(*m.file);
  if (m.options.binary) {
    char head[84] = {};
    std::string h = md.stl_header.empty() ? std::string("MeshPipe") : md.stl_header;
    std::memcpy(head, h.data(), std::min(h.size(), kHeaderSize));
    m.out->put(std::string_view(head, 84));  // count patched in end()
  } else {
    m.name = md.stl_header;
    for (char& c : m.name) {
      if (static_cast<unsigned char>(c) < 0x20 || c == 0x7F) c = ' ';
    }
    m.out->put("solid " + m.name + "\n");
  }
}

void StlWriter::vertices(const VertexBatch& b) {
  Impl& m = *impl_;
  if (!m.begun) throw InvalidArgument("StlWriter: vertices() before begin()");
  if (b.first * 3 != m.positions.size()) {
    throw InvalidArgument("StlWriter: vertex batch starts at " + std::to_string(b.first) +
                          ", expected " + std::to_string(m.positions.size() / 3));
  }
  for (size_t i = 0; i < 3 * b.count; ++i) m.positions.push_back(float(b.positions[i]));
}

void StlWriter::faces(const FaceBatch& b) {
  Impl& m = *impl_;
  if (!m.begun) throw InvalidArgument("StlWriter: faces() before begin()");
  const double* normals = m.normal >= 0 ? b.attributes.at(size_t(m.normal)) : nullptr;
  const double* attrs = m.attribute >= 0 ? b.attributes.at(size_t(m.attribute)) : nullptr;
  uint64_t n_vertices = m.positions.size() / 3;
  for (size_t f = 0; f < b.count; ++f) {
    uint64_t first = b.offsets[f], count = b.offsets[f + 1] - first;
    for (uint64_t c = first; c < first + count; ++c) {
      if (b.indices[c] >= n_vertices) {
        throw InvalidArgument("StlWriter: face " + std::to_string(b.first + f) +
                              " refers to vertex " + std::to_string(b.indices[c]) + " but only " +
                              std::to_string(n_vertices) + " were delivered");
      }
    }
    if (count < 3) {
      ++m.skipped;
      continue;
    }
    if (count > 3) ++m.triangulated;
    uint16_t attr = 0;
    if (attrs) {
      double x = attrs[f];
      attr = x >= 0.0 && x <= 65535.0 ? uint16_t(x) : 0;
    }
    const float* a = &m.positions[3 * b.indices[first]];
    for (uint64_t i = 1; i + 1 < count; ++i) {
      m.triangle(a, &m.positions[3 * b.indices[first + i]],
                 &m.positions[3 * b.indices[first + i + 1]], normals ? normals + 3 * f : nullptr,
                 attr);
    }
  }
}

void StlWriter::end(const ReadStats&) {
  Impl& m = *impl_;
  if (!m.begun) throw InvalidArgument("StlWriter: end() before begin()");
  if (!m.options.binary) m.out->put("endsolid " + m.name + "\n");
  m.out->flush();
  if (m.options.binary) {
    unsigned char count[4];
    store_u32(count, uint32_t(m.triangles));
    m.file->seek(kHeaderSize);
    m.file->write(count, 4);
  }
  m.file->close();
}

}  // namespace meshpipe
