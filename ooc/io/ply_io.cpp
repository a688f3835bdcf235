// PLY reader and writer. Format reference: Greg Turk, "The PLY Polygon File Format", 1994.
//
// Reading goes through one large buffer filled with fread (4 MiB at a time); binary values are
// decoded with memcpy (+ byte swap) and ascii values with std::from_chars. Fixed-size vertex
// records and the common face layout (uchar count, int/uint indices) have fast loops.
#include "ooc/io/ply_io.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include "core/error.h"

namespace meshpipe {

namespace {

// Bytes read at a time. The fuzz build reads little at a time, so that inputs of a few
// kilobytes cross buffer boundaries and a read of one costs no 4 MiB of fresh pages.
#ifdef MESHPIPE_FUZZ_BUFFERS
constexpr size_t kBufferSize = 64;
#else
constexpr size_t kBufferSize = size_t(4) << 20;
#endif

// ---------------------------------------------------------------------------- bytes

bool host_is_little_endian() {
  const uint16_t one = 1;
  unsigned char first;
  std::memcpy(&first, &one, 1);
  return first == 1;
}

inline uint16_t byte_swap(uint16_t v) {
  return static_cast<uint16_t>((v >> 8) | (v << 8));
}
inline uint32_t byte_swap(uint32_t v) {
#if defined(__GNUC__) || defined(__clang__)
  return __builtin_bswap32(v);
#else
  return (v >> 24) | ((v >> 8) & 0xff00u) | ((v << 8) & 0xff0000u) | (v << 24);
#endif
}
inline uint64_t byte_swap(uint64_t v) {
#if defined(__GNUC__) || defined(__clang__)
  return __builtin_bswap64(v);
#else
  return (uint64_t(byte_swap(uint32_t(v))) << 32) | byte_swap(uint32_t(v >> 32));
#endif
}

template <bool Swap, class U>
inline U load_bits(const unsigned char* p) {
  U v;
  std::memcpy(&v, p, sizeof(U));
  if constexpr (Swap) v = byte_swap(v);
  return v;
}

/// Decode one binary value of type `t` at `p` (exact in a double for every type).
template <bool Swap>
inline double load_value(const unsigned char* p, ScalarType t) {
  switch (t) {
    case ScalarType::Int8:
      return static_cast<int8_t>(p[0]);
    case ScalarType::UInt8:
      return p[0];
    case ScalarType::Int16:
      return static_cast<int16_t>(load_bits<Swap, uint16_t>(p));
    case ScalarType::UInt16:
      return load_bits<Swap, uint16_t>(p);
    case ScalarType::Int32:
      return static_cast<int32_t>(load_bits<Swap, uint32_t>(p));
    case ScalarType::UInt32:
      return load_bits<Swap, uint32_t>(p);
    case ScalarType::Float32: {
      const uint32_t u = load_bits<Swap, uint32_t>(p);
      float f;
      std::memcpy(&f, &u, 4);
      return f;
    }
    case ScalarType::Float64: {
      const uint64_t u = load_bits<Swap, uint64_t>(p);
      double d;
      std::memcpy(&d, &u, 8);
      return d;
    }
  }
  return 0.0;
}

template <bool Swap, class T>
inline char* store_bits(char* p, T value) {
  if constexpr (sizeof(T) == 1) {
    std::memcpy(p, &value, 1);
  } else {
    using U = std::conditional_t<sizeof(T) == 2, uint16_t,
                                 std::conditional_t<sizeof(T) == 4, uint32_t, uint64_t>>;
    U u;
    std::memcpy(&u, &value, sizeof(T));
    if constexpr (Swap) u = byte_swap(u);
    std::memcpy(p, &u, sizeof(T));
  }
  return p + sizeof(T);
}

/// Exact conversion of an integral double to int64; false if not integral or out of range.
inline bool to_int64(double d, int64_t* out) {
  if (!(d >= -9.2e18 && d <= 9.2e18)) return false;
  const int64_t v = static_cast<int64_t>(d);
  if (static_cast<double>(v) != d) return false;
  *out = v;
  return true;
}

/// Smallest and largest value of an integer type.
void integer_range(ScalarType t, double* lo, double* hi) {
  switch (t) {
    case ScalarType::Int8:
      *lo = -128, *hi = 127;
      return;
    case ScalarType::UInt8:
      *lo = 0, *hi = 255;
      return;
    case ScalarType::Int16:
      *lo = -32768, *hi = 32767;
      return;
    case ScalarType::UInt16:
      *lo = 0, *hi = 65535;
      return;
    case ScalarType::Int32:
      *lo = -2147483648.0, *hi = 2147483647.0;
      return;
    case ScalarType::UInt32:
      *lo = 0, *hi = 4294967295.0;
      return;
    case ScalarType::Float32:
      *lo = -3.4028234663852886e38, *hi = 3.4028234663852886e38;
      return;
    case ScalarType::Float64:
      *lo = -std::numeric_limits<double>::max(), *hi = std::numeric_limits<double>::max();
      return;
  }
}

std::optional<ScalarType> parse_scalar_type(std::string_view s) {
  struct Name {
    const char* name;
    ScalarType type;
  };
  static const Name kNames[] = {
      {"char", ScalarType::Int8},      {"int8", ScalarType::Int8},
      {"uchar", ScalarType::UInt8},    {"uint8", ScalarType::UInt8},
      {"short", ScalarType::Int16},    {"int16", ScalarType::Int16},
      {"ushort", ScalarType::UInt16},  {"uint16", ScalarType::UInt16},
      {"int", ScalarType::Int32},      {"int32", ScalarType::Int32},
      {"uint", ScalarType::UInt32},    {"uint32", ScalarType::UInt32},
      {"float", ScalarType::Float32},  {"float32", ScalarType::Float32},
      {"double", ScalarType::Float64}, {"float64", ScalarType::Float64},
  };
  for (const Name& n : kNames) {
    if (s == n.name) return n.type;
  }
  return std::nullopt;
}

inline bool is_space(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}

/// Next whitespace-separated token of [*p, end); empty at the end of the line.
inline std::string_view next_token(const char** p, const char* end) {
  const char* s = *p;
  while (s < end && is_space(*s)) ++s;
  const char* t = s;
  while (t < end && !is_space(*t)) ++t;
  *p = t;
  return std::string_view(s, static_cast<size_t>(t - s));
}

std::vector<std::string_view> split_tokens(std::string_view line) {
  std::vector<std::string_view> tokens;
  const char* p = line.data();
  const char* end = p + line.size();
  for (;;) {
    std::string_view t = next_token(&p, end);
    if (t.empty()) break;
    tokens.push_back(t);
  }
  return tokens;
}

bool is_blank(std::string_view line) {
  for (char c : line) {
    if (!is_space(c)) return false;
  }
  return true;
}

enum class ParseResult { kOk, kNotANumber, kOutOfRange };

/// Parse an ascii value of type `t` (integers may be written as 3.0 or 3e2 by some tools).
ParseResult parse_number(std::string_view tok, ScalarType t, double* out) {
  const char* b = tok.data();
  const char* e = b + tok.size();
  if (b < e && *b == '+') ++b;
  if (t == ScalarType::Float32) {
    float f;
    auto r = std::from_chars(b, e, f);
    if (r.ec == std::errc::result_out_of_range) return ParseResult::kOutOfRange;
    if (r.ec != std::errc() || r.ptr != e) return ParseResult::kNotANumber;
    *out = f;
    return ParseResult::kOk;
  }
  if (t == ScalarType::Float64) {
    double d;
    auto r = std::from_chars(b, e, d);
    if (r.ec == std::errc::result_out_of_range) return ParseResult::kOutOfRange;
    if (r.ec != std::errc() || r.ptr != e) return ParseResult::kNotANumber;
    *out = d;
    return ParseResult::kOk;
  }
  double value;
  int64_t i;
  auto r = std::from_chars(b, e, i);
  if (r.ec == std::errc() && r.ptr == e) {
    value = static_cast<double>(i);
  } else if (r.ec == std::errc::result_out_of_range) {
    return ParseResult::kOutOfRange;
  } else {
    double d;
    auto rd = std::from_chars(b, e, d);
    if (rd.ec != std::errc() || rd.ptr != e || !std::isfinite(d)) return ParseResult::kNotANumber;
    if (d != std::floor(d)) return ParseResult::kNotANumber;
    value = d;
  }
  double lo = 0, hi = 0;
  integer_range(t, &lo, &hi);
  if (value < lo || value > hi) return ParseResult::kOutOfRange;
  *out = value;
  return ParseResult::kOk;
}

std::string format_double(double v) {
  char buf[64];
  auto r = std::to_chars(buf, buf + sizeof(buf), v);
  return std::string(buf, r.ptr);
}

// ---------------------------------------------------------------------------- input

/// A file read through one large buffer.
class InputFile {
 public:
  explicit InputFile(const std::string& path) : path_(path) {
    file_ = std::fopen(path.c_str(), "rb");
    if (!file_) throw IoError(path + ": cannot open for reading: " + std::strerror(errno));
    std::setvbuf(file_, nullptr, _IONBF, 0);
    std::error_code ec;
    const auto size = std::filesystem::file_size(path, ec);
    size_ = ec ? 0 : static_cast<uint64_t>(size);
    buf_.resize(kBufferSize);
  }
  ~InputFile() {
    if (file_) std::fclose(file_);
  }
  InputFile(const InputFile&) = delete;
  InputFile& operator=(const InputFile&) = delete;

  /// Make at least `n` bytes available at data(); false if the file ends first.
  bool need(size_t n) { return end_ - pos_ >= n || fill(n); }
  const unsigned char* data() const { return buf_.data() + pos_; }
  size_t available() const { return end_ - pos_; }
  void advance(size_t n) { pos_ += n; }
  /// File offset of data().
  uint64_t offset() const { return base_ + pos_; }
  /// File size (0 if unknown).
  uint64_t size() const { return size_; }

  /// Skip `n` bytes; false if the file ends first.
  bool skip(uint64_t n) {
    while (n > 0) {
      if (available() == 0 && !fill(1)) return false;
      const size_t k = static_cast<size_t>(std::min<uint64_t>(n, available()));
      pos_ += k;
      n -= k;
    }
    return true;
  }

  /// The next line without its '\n' (and '\r'); false at the end of the file. The view is
  /// valid until the buffer is used again.
  bool next_line(std::string_view* line) {
    size_t scanned = 0;  // bytes after pos_ known to hold no '\n'
    for (;;) {
      const unsigned char* start = buf_.data() + pos_;
      const void* nl = std::memchr(start + scanned, '\n', end_ - pos_ - scanned);
      if (nl) {
        const size_t len = static_cast<size_t>(static_cast<const unsigned char*>(nl) - start);
        *line = make_line(start, len);
        pos_ += len + 1;
        return true;
      }
      scanned = end_ - pos_;
      if (!fill(scanned + 1)) {
        if (end_ == pos_) return false;
        const size_t len = end_ - pos_;
        *line = make_line(buf_.data() + pos_, len);
        pos_ = end_;
        return true;
      }
    }
  }

 private:
  static std::string_view make_line(const unsigned char* p, size_t len) {
    if (len > 0 && p[len - 1] == '\r') --len;
    return std::string_view(reinterpret_cast<const char*>(p), len);
  }

  bool fill(size_t n) {
    if (pos_ > 0) {
      std::memmove(buf_.data(), buf_.data() + pos_, end_ - pos_);
      base_ += pos_;
      end_ -= pos_;
      pos_ = 0;
    }
    if (n > buf_.size()) buf_.resize(std::max(n, 2 * buf_.size()));
    while (end_ < n && !eof_) {
      const size_t got = std::fread(buf_.data() + end_, 1, buf_.size() - end_, file_);
      if (got == 0) {
        if (std::ferror(file_)) throw IoError(path_ + ": read failed: " + std::strerror(errno));
        eof_ = true;
      }
      end_ += got;
    }
    return end_ >= n;
  }

  std::string path_;
  std::FILE* file_ = nullptr;
  std::vector<unsigned char> buf_;
  size_t pos_ = 0, end_ = 0;
  uint64_t base_ = 0, size_ = 0;
  bool eof_ = false;
};

// ---------------------------------------------------------------------------- header model

struct PlyProperty {
  std::string name;
  bool list = false;
  ScalarType count_type = ScalarType::UInt8;  // lists only
  ScalarType type = ScalarType::Float32;      // scalar type, or list item type
  uint64_t line = 0;
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> props;
  uint64_t line = 0;
  bool fixed_size() const {
    for (const PlyProperty& p : props) {
      if (p.list) return false;
    }
    return true;
  }
  size_t record_size() const {
    size_t s = 0;
    for (const PlyProperty& p : props) s += scalar_size(p.type);
    return s;
  }
  int find(const std::string& prop_name) const {
    for (size_t i = 0; i < props.size(); ++i) {
      if (props[i].name == prop_name) return static_cast<int>(i);
    }
    return -1;
  }
};

/// What the reader does with one property value.
struct Role {
  enum Kind : uint8_t { kIgnore, kPosition, kAttribute, kIndexList };
  Kind kind = kIgnore;
  int attr = -1;        // attribute index (kAttribute)
  uint32_t comp = 0;    // component (kPosition, kAttribute)
  uint32_t stride = 0;  // values per element in the destination array
  double divide = 0.0;  // normalize; 0 = none
  double* base = nullptr;
  inline void store(size_t slot, double v) const {
    base[stride * slot + comp] = divide != 0.0 ? v / divide : v;
  }
};

struct GroupDef {
  const char* name;
  std::vector<const char*> columns;
  bool last_optional;
};

const std::vector<GroupDef>& group_defs() {
  static const std::vector<GroupDef> kGroups = {
      {"normal", {"nx", "ny", "nz"}, false},
      {"color", {"red", "green", "blue", "alpha"}, true},
      {"color", {"diffuse_red", "diffuse_green", "diffuse_blue", "diffuse_alpha"}, true},
      {"texcoord", {"s", "t"}, false},
      {"texcoord", {"u", "v"}, false},
      {"texcoord", {"texture_u", "texture_v"}, false},
      {"texcoord", {"texture_s", "texture_t"}, false},
  };
  return kGroups;
}

/// Turn the scalar properties of `el` whose role is still kIgnore (and not `excluded`) into
/// attribute specs, grouping normals, colors and texture coordinates. Sets attr/comp/stride/
/// divide of the roles (base pointers are set later).
std::vector<AttributeSpec> group_attributes(const PlyElement& el, std::vector<Role>* roles,
                                            const std::vector<bool>& excluded) {
  const size_t n = el.props.size();
  std::vector<int> group_of(n, -1), comp_of(n, 0);
  struct Group {
    const GroupDef* def;
    std::vector<int> props;
  };
  std::vector<Group> groups;
  std::vector<std::string> used_names;
  auto usable = [&](const char* column) -> int {
    const int i = el.find(column);
    if (i < 0 || el.props[i].list || excluded[i] || group_of[i] >= 0) return -1;
    return i;
  };
  for (const GroupDef& def : group_defs()) {
    if (std::find(used_names.begin(), used_names.end(), def.name) != used_names.end()) continue;
    const size_t required = def.columns.size() - (def.last_optional ? 1 : 0);
    std::vector<int> members;
    bool ok = true;
    for (size_t c = 0; c < required && ok; ++c) {
      const int i = usable(def.columns[c]);
      if (i < 0 || (!members.empty() && el.props[i].type != el.props[members[0]].type)) ok = false;
      if (ok) members.push_back(i);
    }
    if (!ok) continue;
    if (def.last_optional) {
      const int i = usable(def.columns.back());
      if (i >= 0 && el.props[i].type == el.props[members[0]].type) members.push_back(i);
    }
    for (size_t c = 0; c < members.size(); ++c) {
      group_of[members[c]] = static_cast<int>(groups.size());
      comp_of[members[c]] = static_cast<int>(c);
    }
    groups.push_back({&def, members});
    used_names.push_back(def.name);
  }

  std::vector<AttributeSpec> specs;
  std::vector<int> spec_of_group(groups.size(), -1);
  for (size_t i = 0; i < n; ++i) {
    const PlyProperty& p = el.props[i];
    if (p.list || excluded[i]) continue;
    Role& r = (*roles)[i];
    r.kind = Role::kAttribute;
    const int g = group_of[i];
    if (g < 0) {
      AttributeSpec s;
      s.name = p.name;
      s.components = 1;
      s.file_type = p.type;
      s.file_names = {p.name};
      r.attr = static_cast<int>(specs.size());
      r.comp = 0;
      r.stride = 1;
      specs.push_back(std::move(s));
      continue;
    }
    if (spec_of_group[g] < 0) {
      const Group& grp = groups[g];
      AttributeSpec s;
      s.name = grp.def->name;
      s.components = static_cast<int>(grp.props.size());
      s.file_type = p.type;
      for (int m : grp.props) s.file_names.push_back(el.props[m].name);
      if (s.name == "color") {
        if (p.type == ScalarType::UInt8) s.normalize = 255.0;
        if (p.type == ScalarType::UInt16) s.normalize = 65535.0;
      }
      spec_of_group[g] = static_cast<int>(specs.size());
      specs.push_back(std::move(s));
    }
    const AttributeSpec& s = specs[spec_of_group[g]];
    r.attr = spec_of_group[g];
    r.comp = static_cast<uint32_t>(comp_of[i]);
    r.stride = static_cast<uint32_t>(s.components);
    r.divide = s.normalize;
  }
  return specs;
}

// ---------------------------------------------------------------------------- reader

class PlyReader {
 public:
  /// @param check_size  false for the probe of find_the_error()
  PlyReader(const std::string& path, MeshSink& sink, const ReadOptions& options,
            bool check_size = true)
      : path_(path), sink_(sink), options_(options), in_(path), check_size_(check_size) {
    batch_ = std::max<size_t>(1, options.batch_size);
  }

  ReadStats run() {
    parse_header();
    if (check_size_ && !fits_in_file()) find_the_error();
    setup();
    sink_.begin(header_);
    if (format_ == PlyFormat::Ascii) {
      read_data<false, true>();
    } else if ((format_ == PlyFormat::BinaryLittleEndian) != host_is_little_endian()) {
      read_data<true, false>();
    } else {
      read_data<false, false>();
    }
    flush_vertices();
    flush_faces();
    stats_.bytes = in_.offset();
    check_trailing();
    if (small_faces_ > 0) {
      stats_.warnings.push_back(std::to_string(small_faces_) +
                                " faces with fewer than 3 vertices skipped");
    }
    report_progress();
    sink_.end(stats_);
    return stats_;
  }

 private:
  enum Mode { kVertexMode, kFaceMode, kStripMode, kSkipMode };

  // ------------------------------------------------------------------ errors
  [[noreturn]] void fail_line(uint64_t line, const std::string& what) const {
    throw FormatError(path_, line_at(line), what);
  }
  /// `place` is a line number (ascii) or a byte offset (binary).
  [[noreturn]] void fail_at(uint64_t place, const std::string& what) const {
    throw FormatError(path_, ascii_ ? line_at(place) : byte_at(place), what);
  }
  [[noreturn]] void truncated(const PlyElement& el, uint64_t index, uint64_t place) const {
    fail_at(place, "unexpected end of file in " + el.name + " " + std::to_string(index) + " of " +
                       std::to_string(el.count));
  }

  // ------------------------------------------------------------------ header
  void parse_header() {
    if (!in_.need(3) || std::memcmp(in_.data(), "ply", 3) != 0) {
      fail_line(1, "not a PLY file (the first line must be 'ply')");
    }
    std::string_view line;
    in_.next_line(&line);
    line_ = 1;
    if (split_tokens(line).size() != 1 || split_tokens(line)[0] != "ply") {
      fail_line(1, "not a PLY file (the first line must be 'ply')");
    }
    bool have_format = false;
    for (;;) {
      if (!in_.next_line(&line)) fail_line(line_ + 1, "the header ends without end_header");
      ++line_;
      const std::vector<std::string_view> t = split_tokens(line);
      if (t.empty()) continue;
      const std::string_view kw = t[0];
      if (kw == "end_header") {
        if (t.size() != 1) fail_line(line_, "unexpected text after end_header");
        break;
      }
      if (kw == "comment" || kw == "obj_info") {
        // The text after the keyword and one separator, kept exactly.
        const size_t at = static_cast<size_t>(kw.data() - line.data()) + kw.size();
        std::string text(line.substr(at));
        if (!text.empty() && is_space(text[0])) text.erase(0, 1);
        (kw == "comment" ? comments_ : obj_info_).push_back(std::move(text));
      } else if (kw == "format") {
        if (have_format) fail_line(line_, "second format line");
        if (t.size() != 3) fail_line(line_, "malformed format line (expected 'format <type> 1.0')");
        if (t[1] == "ascii") {
          format_ = PlyFormat::Ascii;
        } else if (t[1] == "binary_little_endian") {
          format_ = PlyFormat::BinaryLittleEndian;
        } else if (t[1] == "binary_big_endian") {
          format_ = PlyFormat::BinaryBigEndian;
        } else {
          fail_line(line_, "unknown format '" + std::string(t[1]) +
                               "' (expected ascii, binary_little_endian or binary_big_endian)");
        }
        if (t[2] != "1.0" && t[2] != "1") {
          fail_line(line_, "unsupported PLY version '" + std::string(t[2]) + "' (expected 1.0)");
        }
        have_format = true;
      } else if (kw == "element") {
        if (t.size() != 3)
          fail_line(line_, "malformed element line (expected 'element <name> <count>')");
        PlyElement el;
        el.name = std::string(t[1]);
        el.line = line_;
        auto r = std::from_chars(t[2].data(), t[2].data() + t[2].size(), el.count);
        if (r.ec != std::errc() || r.ptr != t[2].data() + t[2].size()) {
          fail_line(line_,
                    "element count '" + std::string(t[2]) + "' is not a non-negative integer");
        }
        elements_.push_back(std::move(el));
      } else if (kw == "property") {
        if (elements_.empty()) fail_line(line_, "property before any element");
        PlyProperty p;
        p.line = line_;
        if (t.size() >= 2 && t[1] == "list") {
          if (t.size() != 5) {
            fail_line(line_,
                      "malformed property line (expected 'property list <count type> "
                      "<item type> <name>')");
          }
          p.list = true;
          p.count_type = type_or_fail(t[2]);
          p.type = type_or_fail(t[3]);
          p.name = std::string(t[4]);
        } else {
          if (t.size() != 3) {
            fail_line(line_, "malformed property line (expected 'property <type> <name>')");
          }
          p.type = type_or_fail(t[1]);
          p.name = std::string(t[2]);
        }
        PlyElement& el = elements_.back();
        if (el.find(p.name) >= 0) {
          fail_line(line_, "element " + el.name + " has two properties named '" + p.name + "'");
        }
        el.props.push_back(std::move(p));
      } else {
        fail_line(line_, "unknown header keyword '" + std::string(kw) + "'");
      }
    }
    if (!have_format) fail_line(line_, "the header has no format line");
    ascii_ = format_ == PlyFormat::Ascii;
  }

  /// False if the elements the header declares need more bytes than the file has after the
  /// header (binary: the record sizes, lists counted empty; ascii: a line of one character per
  /// property, each followed by a separator). Reading is bound to fail then; meanwhile a sink
  /// given the declared counts would reserve memory for them, and a file of 100 bytes may
  /// declare 10^12 vertices.
  bool fits_in_file() const {
    if (in_.size() == 0) return true;  // size unknown: nothing to compare with
    const uint64_t have = in_.size() - std::min(in_.size(), in_.offset());
    uint64_t need = 0;
    for (const PlyElement& el : elements_) {
      uint64_t record = 0;
      if (format_ == PlyFormat::Ascii) {
        record = 2 * std::max<uint64_t>(1, el.props.size());
      } else {
        for (const PlyProperty& p : el.props) record += scalar_size(p.list ? p.count_type : p.type);
      }
      uint64_t bytes = 0;
      if (__builtin_mul_overflow(el.count, record, &bytes) ||
          __builtin_add_overflow(need, bytes, &need))
        return false;
    }
    if (format_ == PlyFormat::Ascii && need > 0) --need;  // (the last line needs no '\n')
    return need <= have;
  }

  /// Read the file into a sink that keeps nothing, to throw the error a read of data shorter
  /// than the header declares is bound to meet (truncation, or whatever comes first) as a full
  /// read throws it, without a sink having seen the declared counts. Returns if the probe
  /// reads the file to its end after all (it grew).
  void find_the_error() const {
    struct Discard : MeshSink {
      void begin(const StreamHeader&) override {}
      void vertices(const VertexBatch&) override {}
      void faces(const FaceBatch&) override {}
      void end(const ReadStats&) override {}
    } discard;
    ReadOptions quiet = options_;
    quiet.progress = nullptr;
    quiet.batch_size = 1024;  // (its batch arrays are sized for min(batch, declared count))
    PlyReader probe(path_, discard, quiet, false);
    probe.run();
  }

  ScalarType type_or_fail(std::string_view name) const {
    const auto t = parse_scalar_type(name);
    if (!t) fail_line(line_, "unknown property type '" + std::string(name) + "'");
    return *t;
  }

  // ------------------------------------------------------------------ setup
  int find_index_list(const PlyElement& el, bool allow_vertex_index) const {
    int i = el.find("vertex_indices");
    if (i < 0 && allow_vertex_index) i = el.find("vertex_index");
    if (i < 0) {
      fail_line(el.line, "element " + el.name + " has no list property vertex_indices");
    }
    if (!el.props[i].list) {
      fail_line(el.props[i].line, "property " + el.props[i].name + " must be a list");
    }
    return i;
  }

  void setup() {
    for (size_t i = 0; i < elements_.size(); ++i) {
      const PlyElement& el = elements_[i];
      int* slot = el.name == "vertex"      ? &vertex_el_
                  : el.name == "face"      ? &face_el_
                  : el.name == "tristrips" ? &strip_el_
                                           : nullptr;
      if (!slot) continue;
      if (*slot >= 0) fail_line(el.line, "second element " + el.name);
      *slot = static_cast<int>(i);
    }
    for (int fe : {face_el_, strip_el_}) {
      if (fe < 0 || elements_[fe].count == 0) continue;
      if (vertex_el_ < 0) {
        fail_line(elements_[fe].line, "element " + elements_[fe].name +
                                          " has data but the file "
                                          "has no element vertex");
      }
      if (fe < vertex_el_) {
        fail_line(elements_[fe].line,
                  "element " + elements_[fe].name + " before element vertex is not supported");
      }
    }

    FileMetadata& meta = header_.metadata;
    meta.comments = comments_;
    meta.obj_info = obj_info_;
    meta.source_format = ply_source_format(format_);

    // Vertices.
    if (vertex_el_ >= 0) {
      const PlyElement& el = elements_[vertex_el_];
      vcount_ = el.count;
      vroles_.assign(el.props.size(), Role());
      std::vector<bool> excluded(el.props.size(), false);
      const char* axes[3] = {"x", "y", "z"};
      for (uint32_t c = 0; c < 3; ++c) {
        const int i = el.find(axes[c]);
        if (i < 0) fail_line(el.line, std::string("element vertex has no property ") + axes[c]);
        if (el.props[i].list) {
          fail_line(el.props[i].line,
                    std::string("property ") + axes[c] + " must be a scalar, not a list");
        }
        vroles_[i].kind = Role::kPosition;
        vroles_[i].comp = c;
        vroles_[i].stride = 3;
        excluded[i] = true;
        if (c == 0 && el.props[i].type == ScalarType::Float64) {
          header_.precision = Precision::Float64;
        }
      }
      meta.vertex_attributes = group_attributes(el, &vroles_, excluded);
      for (const PlyProperty& p : el.props) {
        if (p.list) {
          stats_.warnings.push_back("vertex list property '" + p.name + "' skipped");
        }
      }
    }
    vcap_ = static_cast<size_t>(std::max<uint64_t>(1, std::min<uint64_t>(batch_, vcount_)));
    vpos_.assign(3 * vcap_, 0.0);
    vattr_.resize(meta.vertex_attributes.size());
    for (size_t k = 0; k < vattr_.size(); ++k) {
      vattr_[k].assign(vcap_ * meta.vertex_attributes[k].components, 0.0);
    }
    for (Role& r : vroles_) {
      if (r.kind == Role::kPosition) r.base = vpos_.data();
      if (r.kind == Role::kAttribute) r.base = vattr_[r.attr].data();
    }

    // Faces.
    uint64_t face_total = 0;
    if (face_el_ >= 0) {
      const PlyElement& el = elements_[face_el_];
      face_total = el.count;
      froles_.assign(el.props.size(), Role());
      std::vector<bool> excluded(el.props.size(), false);
      const int li = find_index_list(el, true);
      froles_[li].kind = Role::kIndexList;
      excluded[li] = true;
      meta.face_count_type = el.props[li].count_type;
      meta.face_index_type = el.props[li].type;
      meta.face_attributes = group_attributes(el, &froles_, excluded);
      for (size_t i = 0; i < el.props.size(); ++i) {
        if (el.props[i].list && static_cast<int>(i) != li) {
          stats_.warnings.push_back("face list property '" + el.props[i].name + "' skipped");
        }
      }
    }
    bool strips = false;
    if (strip_el_ >= 0) {
      const PlyElement& el = elements_[strip_el_];
      sroles_.assign(el.props.size(), Role());
      const int li = find_index_list(el, false);
      sroles_[li].kind = Role::kIndexList;
      for (size_t i = 0; i < el.props.size(); ++i) {
        if (static_cast<int>(i) != li) {
          stats_.warnings.push_back("tristrips property '" + el.props[i].name + "' skipped");
        }
      }
      const ScalarType it = el.props[li].type;
      if (it == ScalarType::UInt8 || it == ScalarType::UInt16 || it == ScalarType::UInt32) {
        double lo = 0, hi = 0;
        integer_range(it, &lo, &hi);
        strip_restart_ = static_cast<int64_t>(hi);
      }
      if (el.count > 0) {
        strips = true;
        if (!meta.face_attributes.empty()) {
          stats_.warnings.push_back("face attributes of tristrip triangles set to 0");
        }
      }
    }
    header_.source = path_;
    header_.vertex_count = vcount_;
    if (!strips) header_.face_count = face_total;
    // With tristrips the triangle count is unknown: a huge batch_size is capped (still "at most").
    fcap_ = static_cast<size_t>(
        std::max<uint64_t>(1, std::min<uint64_t>(batch_, strips ? uint64_t(1) << 22 : face_total)));
    fattr_.resize(meta.face_attributes.size());
    for (size_t k = 0; k < fattr_.size(); ++k) {
      fattr_[k].assign(fcap_ * meta.face_attributes[k].components, 0.0);
    }
    for (Role& r : froles_) {
      if (r.kind == Role::kAttribute) r.base = fattr_[r.attr].data();
    }
    foffsets_.assign(fcap_ + 1, 0);
    findices_.resize(std::min<size_t>(3 * fcap_, size_t(1) << 20));
  }

  // ------------------------------------------------------------------ batches
  void report_progress() {
    if (!options_.progress) return;
    const double fraction =
        in_.size() > 0 ? std::min(1.0, static_cast<double>(in_.offset()) / in_.size()) : 1.0;
    if (!options_.progress(fraction)) throw Cancelled();
  }

  void flush_vertices() {
    if (vn_ == 0) return;
    VertexBatch b;
    b.first = stats_.vertices;
    b.count = vn_;
    b.positions = vpos_.data();
    for (const auto& a : vattr_) b.attributes.push_back(a.data());
    sink_.vertices(b);
    stats_.vertices += vn_;
    vn_ = 0;
    report_progress();
  }

  void flush_faces() {
    if (fn_ == 0) return;
    FaceBatch b;
    b.first = stats_.faces;
    b.count = fn_;
    b.offsets = foffsets_.data();
    b.indices = findices_.data();
    for (const auto& a : fattr_) b.attributes.push_back(a.data());
    sink_.faces(b);
    stats_.faces += fn_;
    fn_ = 0;
    fi_ = 0;
    report_progress();
  }

  /// The vertex in slot vn_ is complete: keep it, or reject it for a non-finite coordinate.
  inline void finish_vertex(uint64_t index, uint64_t place) {
    const double* p = &vpos_[3 * vn_];
    if (!(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]))) {
      if (!options_.lenient) {
        fail_at(place, "vertex " + std::to_string(index) + " has a non-finite coordinate (" +
                           format_double(p[0]) + " " + format_double(p[1]) + " " +
                           format_double(p[2]) + ")");
      }
      ++stats_.skipped_vertices;
      bad_.push_back(index);
      return;
    }
    if (++vn_ == vcap_) flush_vertices();
  }

  /// Delivered index of file vertex `v`, or false if the face using it must be skipped.
  inline bool resolve(int64_t v, const char* what, uint64_t face, uint64_t place, uint64_t* out) {
    if (v < 0 || static_cast<uint64_t>(v) >= vcount_) {
      if (!options_.lenient) {
        const std::string which = std::string(what) + " " + std::to_string(face);
        if (v == std::numeric_limits<int64_t>::min()) {
          fail_at(place, which + ": vertex index is not an integer");
        }
        fail_at(place, which + ": vertex index " + std::to_string(v) +
                           " out of range (the file has " + std::to_string(vcount_) + " vertices)");
      }
      return false;
    }
    uint64_t r = static_cast<uint64_t>(v);
    if (!bad_.empty()) {
      auto it = std::lower_bound(bad_.begin(), bad_.end(), r);
      if (it != bad_.end() && *it == r) return false;
      r -= static_cast<uint64_t>(it - bad_.begin());
    }
    *out = r;
    return true;
  }

  inline void push_index(int64_t v, uint64_t face, uint64_t place, bool* ok) {
    uint64_t r;
    if (resolve(v, "face", face, place, &r)) {
      if (*ok) append_index(r);
    } else {
      *ok = false;
    }
  }

  /// Make room for `n` more indices after the fi_ in use.
  inline void reserve_indices(size_t n) {
    if (fi_ + n > findices_.size()) findices_.resize(std::max(fi_ + n, 2 * findices_.size()));
  }
  inline void append_index(uint64_t r) {
    reserve_indices(1);
    findices_[fi_++] = r;
  }

  /// The face in slot fn_ (indices foffsets_[fn_] .. fi_) is complete.
  inline void finish_face(bool ok) {
    const uint64_t start = foffsets_[fn_];
    if (!ok || fi_ - start < 3) {
      if (ok) ++small_faces_;
      ++stats_.skipped_faces;
      fi_ = start;
      return;
    }
    foffsets_[++fn_] = fi_;
    if (fn_ == fcap_) flush_faces();
  }

  static constexpr uint64_t kBadIndex = std::numeric_limits<uint64_t>::max();

  inline void strip_index(int64_t v, uint64_t strip, uint64_t place) {
    if (v == -1 || v == strip_restart_) {
      strip_n_ = 0;
      return;
    }
    uint64_t r;
    if (!resolve(v, "tristrip", strip, place, &r)) r = kBadIndex;
    if (strip_n_ >= 2) {
      if (((strip_n_ - 2) & 1) == 0) {
        emit_triangle(strip_a_, strip_b_, r);
      } else {
        emit_triangle(strip_b_, strip_a_, r);
      }
    }
    strip_a_ = strip_b_;
    strip_b_ = r;
    ++strip_n_;
  }

  void emit_triangle(uint64_t a, uint64_t b, uint64_t c) {
    if (a == kBadIndex || b == kBadIndex || c == kBadIndex) {
      ++stats_.skipped_faces;
      return;
    }
    if (a == b || b == c || a == c) return;  // strip padding
    append_index(a);
    append_index(b);
    append_index(c);
    for (size_t k = 0; k < fattr_.size(); ++k) {
      const size_t comps = header_.metadata.face_attributes[k].components;
      std::fill_n(fattr_[k].begin() + comps * fn_, comps, 0.0);
    }
    finish_face(true);
  }

  // ------------------------------------------------------------------ data
  template <bool Swap, bool Ascii>
  void read_data() {
    for (size_t e = 0; e < elements_.size(); ++e) {
      const PlyElement& el = elements_[e];
      const int ei = static_cast<int>(e);
      if (ei == vertex_el_) {
        if (Ascii) {
          read_vertices_ascii(el);
        } else {
          read_vertices_binary<Swap>(el);
        }
        flush_vertices();
      } else if (ei == face_el_) {
        if (Ascii) {
          for (uint64_t i = 0; i < el.count; ++i) {
            bool ok = true;
            read_record_ascii<kFaceMode>(el, froles_, i, fn_, &ok);
            finish_face(ok);
          }
        } else {
          read_faces_binary<Swap>(el);
        }
      } else if (ei == strip_el_) {
        for (uint64_t i = 0; i < el.count; ++i) {
          bool ok = true;
          strip_n_ = 0;
          if (Ascii) {
            read_record_ascii<kStripMode>(el, sroles_, i, 0, &ok);
          } else {
            read_record_binary<Swap, kStripMode>(el, sroles_, i, 0, &ok);
          }
          ++stats_.tristrips;
        }
      } else {
        skip_element<Swap, Ascii>(el);
      }
    }
  }

  /// One binary record of `el`, values going to `slot` of the roles' arrays.
  template <bool Swap, int M>
  void read_record_binary(const PlyElement& el, const std::vector<Role>& roles, uint64_t index,
                          size_t slot, bool* ok) {
    const uint64_t rec = in_.offset();
    for (size_t i = 0; i < el.props.size(); ++i) {
      const PlyProperty& p = el.props[i];
      const Role::Kind kind = M == kSkipMode ? Role::kIgnore : roles[i].kind;
      if (!p.list) {
        const size_t sz = scalar_size(p.type);
        if (!in_.need(sz)) truncated(el, index, rec);
        if (kind != Role::kIgnore) roles[i].store(slot, load_value<Swap>(in_.data(), p.type));
        in_.advance(sz);
        continue;
      }
      const size_t csz = scalar_size(p.count_type);
      if (!in_.need(csz)) truncated(el, index, rec);
      const int64_t count = list_count(load_value<Swap>(in_.data(), p.count_type), el, index, rec);
      in_.advance(csz);
      const size_t isz = scalar_size(p.type);
      if (kind != Role::kIndexList) {
        if (!in_.skip(static_cast<uint64_t>(count) * isz)) truncated(el, index, rec);
        continue;
      }
      for (int64_t k = 0; k < count; ++k) {
        if (!in_.need(isz)) truncated(el, index, rec);
        const int64_t v = index_value(load_value<Swap>(in_.data(), p.type));
        in_.advance(isz);
        if (M == kFaceMode) {
          push_index(v, index, rec, ok);
        } else {
          strip_index(v, index, rec);
        }
      }
    }
  }

  int64_t list_count(double d, const PlyElement& el, uint64_t index, uint64_t place) const {
    int64_t count;
    if (!to_int64(d, &count)) {
      fail_at(place, el.name + " " + std::to_string(index) + ": list count " + format_double(d) +
                         " is not an integer");
    }
    if (count < 0) {
      fail_at(place, el.name + " " + std::to_string(index) + ": negative list count " +
                         std::to_string(count));
    }
    return count;
  }

  static int64_t index_value(double d) {
    int64_t v;
    return to_int64(d, &v) ? v : std::numeric_limits<int64_t>::min();
  }

  template <bool Swap>
  void read_vertices_binary(const PlyElement& el) {
    if (!el.fixed_size()) {
      for (uint64_t i = 0; i < el.count; ++i) {
        const uint64_t rec = in_.offset();
        bool ok = true;
        read_record_binary<Swap, kVertexMode>(el, vroles_, i, vn_, &ok);
        finish_vertex(i, rec);
      }
      return;
    }
    struct Field {
      size_t offset;
      ScalarType type;
      Role role;
    };
    std::vector<Field> fields;
    size_t offset = 0;
    bool xyz_float = el.props.size() >= 3;
    for (size_t i = 0; i < el.props.size(); ++i) {
      const PlyProperty& p = el.props[i];
      if (vroles_[i].kind != Role::kIgnore) fields.push_back({offset, p.type, vroles_[i]});
      if (i < 3 && !(vroles_[i].kind == Role::kPosition && vroles_[i].comp == i &&
                     p.type == ScalarType::Float32)) {
        xyz_float = false;
      }
      offset += scalar_size(p.type);
    }
    const size_t stride = offset;
    // Fast path: x y z float32 first, the rest through the generic field loop.
    const size_t first_field = xyz_float ? 3 : 0;
    uint64_t i = 0;
    while (i < el.count) {
      if (!in_.need(stride)) truncated(el, i, in_.offset());
      const size_t n = static_cast<size_t>(
          std::min<uint64_t>({in_.available() / stride, el.count - i, vcap_ - vn_}));
      const unsigned char* p = in_.data();
      const uint64_t base = in_.offset();
      for (size_t r = 0; r < n; ++r, p += stride) {
        if (xyz_float) {
          double* dst = &vpos_[3 * vn_];
          for (int c = 0; c < 3; ++c) {
            const uint32_t u = load_bits<Swap, uint32_t>(p + 4 * c);
            float f;
            std::memcpy(&f, &u, 4);
            dst[c] = f;
          }
        }
        for (size_t k = first_field; k < fields.size(); ++k) {
          const Field& f = fields[k];
          f.role.store(vn_, load_value<Swap>(p + f.offset, f.type));
        }
        finish_vertex(i + r, base + r * stride);
      }
      in_.advance(n * stride);
      i += n;
    }
  }

  template <bool Swap>
  void read_faces_binary(const PlyElement& el) {
    const PlyProperty& list = el.props[0];
    const bool fast = el.props.size() == 1 && froles_[0].kind == Role::kIndexList &&
                      list.count_type == ScalarType::UInt8 &&
                      (list.type == ScalarType::Int32 || list.type == ScalarType::UInt32);
    const bool is_signed = list.type == ScalarType::Int32;
    uint64_t i = 0;
    while (i < el.count) {
      if (fast && bad_.empty()) {
        // Triangles fully inside the buffer: 13 bytes each.
        const unsigned char* p = in_.data();
        const unsigned char* end = p + in_.available();
        const uint64_t limit = std::min<uint64_t>(el.count - i, fcap_ - fn_);
        reserve_indices(3 * static_cast<size_t>(std::min<uint64_t>(limit, in_.available() / 13)));
        uint64_t* out = findices_.data() + fi_;
        uint64_t* offsets = foffsets_.data() + fn_;
        uint64_t done = 0;
        while (done < limit && end - p >= 13 && p[0] == 3) {
          bool in_range = true;
          for (int c = 0; c < 3; ++c) {
            const uint32_t u = load_bits<Swap, uint32_t>(p + 1 + 4 * c);
            const int64_t s =
                is_signed ? static_cast<int64_t>(static_cast<int32_t>(u)) : static_cast<int64_t>(u);
            out[c] = static_cast<uint64_t>(s);
            in_range &= out[c] < vcount_;  // negative values wrap to huge ones
          }
          if (!in_range) break;  // the generic path reports or skips it
          out += 3;
          offsets[1] = offsets[0] + 3;
          ++offsets;
          ++done;
          p += 13;
        }
        fi_ += 3 * static_cast<size_t>(done);
        fn_ += static_cast<size_t>(done);
        in_.advance(static_cast<size_t>(p - in_.data()));
        i += done;
        if (fn_ == fcap_) flush_faces();
        if (i == el.count) break;
        if (done == limit && done > 0) continue;
      }
      bool ok = true;
      read_record_binary<Swap, kFaceMode>(el, froles_, i, fn_, &ok);
      finish_face(ok);
      ++i;
    }
  }

  /// The next non-blank ascii line of element `el` (record `index`).
  std::string_view next_data_line(const PlyElement& el, uint64_t index) {
    std::string_view line;
    do {
      if (!in_.next_line(&line)) {
        fail_line(line_ + 1, "unexpected end of file: " + el.name + " " + std::to_string(index) +
                                 " of " + std::to_string(el.count) + " is missing");
      }
      ++line_;
    } while (is_blank(line));
    return line;
  }

  /// Parse an ascii value; `kind` ("property", "the count of list", "list") and `prop` name it
  /// in messages.
  inline double ascii_value(std::string_view tok, ScalarType type, const PlyElement& el,
                            uint64_t index, const char* kind, const PlyProperty& prop) const {
    double v = 0.0;
    const ParseResult r = parse_number(tok, type, &v);
    if (r == ParseResult::kOk) return v;
    const std::string what = std::string(kind) + " '" + prop.name + "'";
    switch (r) {
      case ParseResult::kOk:
        return v;
      case ParseResult::kNotANumber:
        fail_line(line_, el.name + " " + std::to_string(index) + ": '" + std::string(tok) +
                             "' is not a valid " + scalar_name(type) + " value for " + what);
      case ParseResult::kOutOfRange:
        fail_line(line_, el.name + " " + std::to_string(index) + ": value '" + std::string(tok) +
                             "' does not fit the " + scalar_name(type) + " type of " + what);
    }
    return v;
  }

  template <int M>
  void read_record_ascii(const PlyElement& el, const std::vector<Role>& roles, uint64_t index,
                         size_t slot, bool* ok) {
    const std::string_view line = next_data_line(el, index);
    const char* p = line.data();
    const char* end = p + line.size();
    auto token = [&](const PlyProperty& prop) {
      const std::string_view t = next_token(&p, end);
      if (t.empty()) {
        fail_line(line_, "too few values for " + el.name + " " + std::to_string(index) +
                             " (property '" + prop.name + "' is missing)");
      }
      return t;
    };
    for (size_t i = 0; i < el.props.size(); ++i) {
      const PlyProperty& prop = el.props[i];
      const Role::Kind kind = M == kSkipMode ? Role::kIgnore : roles[i].kind;
      if (!prop.list) {
        const std::string_view t = token(prop);
        if (kind != Role::kIgnore) {
          roles[i].store(slot, ascii_value(t, prop.type, el, index, "property", prop));
        }
        continue;
      }
      const std::string_view ct = token(prop);
      const int64_t count = list_count(
          ascii_value(ct, prop.count_type, el, index, "the count of list", prop), el, index, line_);
      for (int64_t k = 0; k < count; ++k) {
        const std::string_view t = token(prop);
        if (kind != Role::kIndexList) continue;
        const int64_t v = index_value(ascii_value(t, prop.type, el, index, "list", prop));
        if (M == kFaceMode) {
          push_index(v, index, line_, ok);
        } else {
          strip_index(v, index, line_);
        }
      }
    }
    if (!next_token(&p, end).empty()) {
      fail_line(line_, "too many values for " + el.name + " " + std::to_string(index) +
                           " (the header declares " + std::to_string(el.props.size()) +
                           " properties)");
    }
  }

  void read_vertices_ascii(const PlyElement& el) {
    for (uint64_t i = 0; i < el.count; ++i) {
      bool ok = true;
      read_record_ascii<kVertexMode>(el, vroles_, i, vn_, &ok);
      finish_vertex(i, line_);
    }
  }

  template <bool Swap, bool Ascii>
  void skip_element(const PlyElement& el) {
    if (el.count > 0) {
      stats_.skipped_elements += el.count;
      stats_.warnings.push_back("element '" + el.name + "' skipped (" + std::to_string(el.count) +
                                " instances)");
    }
    if (Ascii) {
      for (uint64_t i = 0; i < el.count; ++i) next_data_line(el, i);
      return;
    }
    if (el.fixed_size()) {
      const uint64_t start = in_.offset();
      const uint64_t stride = el.record_size();
      if (!in_.skip(el.count * stride)) {
        const uint64_t index = stride > 0 ? (in_.offset() - start) / stride : 0;
        truncated(el, index, start + index * stride);
      }
      return;
    }
    for (uint64_t i = 0; i < el.count; ++i) {
      bool ok = true;
      read_record_binary<Swap, kSkipMode>(el, {}, i, 0, &ok);
    }
  }

  void check_trailing() {
    if (ascii_) {
      std::string_view line;
      uint64_t extra = 0;
      while (in_.next_line(&line)) {
        if (!is_blank(line)) ++extra;
      }
      if (extra > 0) {
        stats_.warnings.push_back(std::to_string(extra) + " lines after the last element ignored");
      }
    } else if (in_.need(1)) {
      const uint64_t at = in_.offset();
      while (in_.available() > 0) {
        in_.advance(in_.available());
        if (!in_.need(1)) break;
      }
      stats_.warnings.push_back(std::to_string(in_.offset() - at) +
                                " bytes after the last element ignored");
    }
  }

  // ------------------------------------------------------------------ state
  std::string path_;
  MeshSink& sink_;
  const ReadOptions& options_;
  InputFile in_;
  bool check_size_ = true;
  size_t batch_ = 1;

  PlyFormat format_ = PlyFormat::Ascii;
  bool ascii_ = true;
  std::vector<PlyElement> elements_;
  std::vector<std::string> comments_, obj_info_;
  uint64_t line_ = 0;  // lines consumed so far (ascii data and header)

  int vertex_el_ = -1, face_el_ = -1, strip_el_ = -1;
  std::vector<Role> vroles_, froles_, sroles_;
  StreamHeader header_;
  ReadStats stats_;
  uint64_t vcount_ = 0;
  std::vector<uint64_t> bad_;  // file indices of skipped vertices, ascending

  size_t vcap_ = 1, vn_ = 0;
  std::vector<double> vpos_;
  std::vector<std::vector<double>> vattr_;

  size_t fcap_ = 1, fn_ = 0;
  std::vector<uint64_t> foffsets_;  // fcap_ + 1 entries; foffsets_[0] == 0
  std::vector<uint64_t> findices_;  // indices in use: [0, fi_)
  size_t fi_ = 0;
  std::vector<std::vector<double>> fattr_;
  uint64_t small_faces_ = 0;

  int64_t strip_restart_ = -1;
  uint64_t strip_n_ = 0, strip_a_ = 0, strip_b_ = 0;
};

}  // namespace

// ---------------------------------------------------------------------------- public reading

const char* ply_source_format(PlyFormat format) {
  switch (format) {
    case PlyFormat::Ascii:
      return "ply-ascii";
    case PlyFormat::BinaryLittleEndian:
      return "ply-binary-le";
    case PlyFormat::BinaryBigEndian:
      return "ply-binary-be";
  }
  return "ply-binary-le";
}

std::optional<PlyFormat> ply_format_from_source(const std::string& source_format) {
  if (source_format == "ply-ascii") return PlyFormat::Ascii;
  if (source_format == "ply-binary-le") return PlyFormat::BinaryLittleEndian;
  if (source_format == "ply-binary-be") return PlyFormat::BinaryBigEndian;
  return std::nullopt;
}

ReadStats read_ply(const std::string& path, MeshSink& sink, const ReadOptions& options) {
  PlyReader reader(path, sink, options);
  return reader.run();
}

// ---------------------------------------------------------------------------- writer

struct PlyWriter::Impl {
  enum State { kOpen, kBegun, kEnded };

  std::string path;
  PlyWriteOptions options;
  std::FILE* file = nullptr;
  std::vector<char> buf;
  size_t used = 0;
  State state = kOpen;
  PlyFormat format = PlyFormat::BinaryLittleEndian;
  bool swap = false;
  bool positions_double = false;
  std::vector<AttributeSpec> vattrs, fattrs;
  ScalarType count_type = ScalarType::UInt8, index_type = ScalarType::Int32;
  uint64_t vertex_count = 0, face_count = 0, vertices_done = 0, faces_done = 0;
  bool vertices_closed = false;  // faces started: no more vertices
  // Where the declared counts stand in the header, and their widths, for end() to patch.
  size_t vertex_count_at = 0, vertex_count_width = 0, face_count_at = 0, face_count_width = 0;
  size_t vertex_values = 3;  // values per vertex record
  size_t face_attr_values = 0;

  [[noreturn]] void invalid(const std::string& what) const {
    throw InvalidArgument("PlyWriter " + path + ": " + what);
  }

  void flush() {
    if (used == 0) return;
    const size_t wrote = std::fwrite(buf.data(), 1, used, file);
    if (wrote != used) {
      const int err = errno;
      throw IoError(path + ": write failed: " + std::strerror(err));
    }
    used = 0;
  }
  /// Room for `n` bytes at the end of the buffer (flushes first if needed).
  char* room(size_t n) {
    if (used + n > buf.size()) {
      flush();
      if (n > buf.size()) buf.resize(n);
    }
    return buf.data() + used;
  }
  void put_text(const std::string& s) {
    char* p = room(s.size());
    std::memcpy(p, s.data(), s.size());
    used += s.size();
  }

  /// The integer to write for `v` in an integer column.
  int64_t integer_value(double v, ScalarType t, double normalize, const std::string& column) const {
    double x = normalize > 0 ? v * normalize : v;
    if (std::isnan(x)) invalid("NaN value for integer column '" + column + "'");
    x = std::round(x);
    double lo = 0, hi = 0;
    integer_range(t, &lo, &hi);
    if (normalize > 0) {
      x = std::min(std::max(x, lo), hi);
    } else if (t == ScalarType::UInt32 && x < 0 && x >= -2147483648.0) {
      x += 4294967296.0;  // an int32 property holding a uint32 bit pattern
    }
    if (x < lo || x > hi) {
      invalid("value " + format_double(v) + " of column '" + column + "' does not fit type " +
              scalar_name(t));
    }
    return static_cast<int64_t>(x);
  }

  template <bool Swap>
  static char* put_binary_int(char* p, int64_t i, ScalarType t) {
    switch (t) {
      case ScalarType::Int8:
        return store_bits<Swap>(p, static_cast<int8_t>(i));
      case ScalarType::UInt8:
        return store_bits<Swap>(p, static_cast<uint8_t>(i));
      case ScalarType::Int16:
        return store_bits<Swap>(p, static_cast<int16_t>(i));
      case ScalarType::UInt16:
        return store_bits<Swap>(p, static_cast<uint16_t>(i));
      case ScalarType::Int32:
        return store_bits<Swap>(p, static_cast<int32_t>(i));
      case ScalarType::UInt32:
        return store_bits<Swap>(p, static_cast<uint32_t>(i));
      case ScalarType::Float32:
        return store_bits<Swap>(p, static_cast<float>(i));
      case ScalarType::Float64:
        return store_bits<Swap>(p, static_cast<double>(i));
    }
    return p;
  }

  /// Write one value (`column` names it in messages) at p; returns the end.
  char* put_value(char* p, double v, ScalarType t, double normalize, const std::string& column) {
    if (format == PlyFormat::Ascii) {
      std::to_chars_result r;
      if (t == ScalarType::Float32) {
        r = std::to_chars(p, p + 32, static_cast<float>(v));
      } else if (t == ScalarType::Float64) {
        r = std::to_chars(p, p + 32, v);
      } else {
        r = std::to_chars(p, p + 32, integer_value(v, t, normalize, column));
      }
      *r.ptr = ' ';
      return r.ptr + 1;
    }
    if (t == ScalarType::Float32) {
      const float f = static_cast<float>(v);
      return swap ? store_bits<true>(p, f) : store_bits<false>(p, f);
    }
    if (t == ScalarType::Float64) return swap ? store_bits<true>(p, v) : store_bits<false>(p, v);
    const int64_t i = integer_value(v, t, normalize, column);
    return swap ? put_binary_int<true>(p, i, t) : put_binary_int<false>(p, i, t);
  }

  /// Write an exact integer (list count or index) at p.
  char* put_integer(char* p, uint64_t i, ScalarType t) {
    if (format == PlyFormat::Ascii) {
      auto r = std::to_chars(p, p + 32, i);
      *r.ptr = ' ';
      return r.ptr + 1;
    }
    return swap ? put_binary_int<true>(p, static_cast<int64_t>(i), t)
                : put_binary_int<false>(p, static_cast<int64_t>(i), t);
  }

  /// End of a record: ascii turns the last separator into a newline.
  void finish_record(char* start, char* p) {
    if (format == PlyFormat::Ascii && p > start) p[-1] = '\n';
    used += static_cast<size_t>(p - start);
    if (used >= kBufferSize) flush();
  }

  static bool fits(uint64_t i, ScalarType t) {
    double lo = 0, hi = 0;
    integer_range(t, &lo, &hi);
    if (t == ScalarType::Float32) return i <= (uint64_t(1) << 24);
    if (t == ScalarType::Float64) return i <= (uint64_t(1) << 53);
    return static_cast<double>(i) <= hi;
  }
};

namespace {

bool valid_name(const std::string& s) {
  if (s.empty()) return false;
  for (char c : s) {
    if (is_space(c) || c == '\n') return false;
  }
  return true;
}

std::vector<std::string> column_names(const AttributeSpec& s) {
  if (static_cast<int>(s.file_names.size()) == s.components) return s.file_names;
  if (s.components == 1) return {s.name};
  static const char* kNormal[] = {"nx", "ny", "nz"};
  static const char* kColor[] = {"red", "green", "blue", "alpha"};
  static const char* kTex[] = {"s", "t"};
  std::vector<std::string> names;
  for (int c = 0; c < s.components; ++c) {
    if (s.name == "normal" && s.components == 3) {
      names.push_back(kNormal[c]);
    } else if (s.name == "color" && s.components >= 3) {
      names.push_back(kColor[c]);
    } else if (s.name == "texcoord" && s.components == 2) {
      names.push_back(kTex[c]);
    } else {
      names.push_back(s.name + "_" + std::to_string(c));
    }
  }
  return names;
}

}  // namespace

PlyWriter::PlyWriter(const std::string& path, const PlyWriteOptions& options)
    : impl_(std::make_unique<Impl>()) {
  impl_->path = path;
  impl_->options = options;
  impl_->file = std::fopen(path.c_str(), "wb");
  if (!impl_->file) throw IoError(path + ": cannot open for writing: " + std::strerror(errno));
  std::setvbuf(impl_->file, nullptr, _IONBF, 0);
  impl_->buf.resize(kBufferSize + 4096);
}

PlyWriter::~PlyWriter() {
  if (impl_->file) std::fclose(impl_->file);
}

PlyFormat PlyWriter::format() const {
  return impl_->format;
}

void PlyWriter::begin(const StreamHeader& header) {
  Impl& w = *impl_;
  if (w.state != Impl::kOpen) w.invalid("begin() called twice");
  if (!header.vertex_count || !header.face_count) {
    w.invalid("the stream header must give vertex_count and face_count");
  }
  const FileMetadata& meta = header.metadata;
  if (w.options.format) {
    w.format = *w.options.format;
  } else {
    w.format = ply_format_from_source(meta.source_format).value_or(PlyFormat::BinaryLittleEndian);
  }
  w.swap = w.format != PlyFormat::Ascii &&
           (w.format == PlyFormat::BinaryLittleEndian) != host_is_little_endian();
  w.positions_double = header.precision == Precision::Float64;
  w.vertex_count = *header.vertex_count;
  w.face_count = *header.face_count;
  w.vattrs = meta.vertex_attributes;
  w.fattrs = meta.face_attributes;
  w.count_type = meta.face_count_type;
  w.index_type = meta.face_index_type;

  std::string h = "ply\nformat ";
  h += w.format == PlyFormat::Ascii                ? "ascii"
       : w.format == PlyFormat::BinaryLittleEndian ? "binary_little_endian"
                                                   : "binary_big_endian";
  h += " 1.0\n";
  for (const std::string& c : meta.comments) {
    if (c.find_first_of("\r\n") != std::string::npos) w.invalid("comment with a line break");
    h += "comment " + c + "\n";
  }
  for (const std::string& c : meta.obj_info) {
    if (c.find_first_of("\r\n") != std::string::npos) w.invalid("obj_info with a line break");
    h += "obj_info " + c + "\n";
  }
  auto add_properties = [&](std::vector<AttributeSpec>* specs, std::vector<std::string> names,
                            size_t* values) {
    for (AttributeSpec& s : *specs) {
      if (s.components < 1 || s.components > 4) {
        w.invalid("attribute '" + s.name + "' has " + std::to_string(s.components) +
                  " components (1..4 allowed)");
      }
      s.file_names = column_names(s);
      for (const std::string& n : s.file_names) {
        if (!valid_name(n)) w.invalid("column name '" + n + "' cannot be written to PLY");
        if (std::find(names.begin(), names.end(), n) != names.end()) {
          w.invalid("two columns named '" + n + "'");
        }
        names.push_back(n);
        h += std::string("property ") + scalar_name(s.file_type) + " " + n + "\n";
      }
      *values += s.components;
    }
  };
  h += "element vertex ";
  w.vertex_count_at = h.size();
  h += std::to_string(w.vertex_count);
  w.vertex_count_width = h.size() - w.vertex_count_at;
  h += "\n";
  const char* pt = w.positions_double ? "double" : "float";
  for (const char* axis : {"x", "y", "z"}) h += std::string("property ") + pt + " " + axis + "\n";
  w.vertex_values = 3;
  add_properties(&w.vattrs, {"x", "y", "z"}, &w.vertex_values);
  h += "element face ";
  w.face_count_at = h.size();
  h += std::to_string(w.face_count);
  w.face_count_width = h.size() - w.face_count_at;
  h += "\n";
  h += std::string("property list ") + scalar_name(w.count_type) + " " + scalar_name(w.index_type) +
       " vertex_indices\n";
  w.face_attr_values = 0;
  add_properties(&w.fattrs, {"vertex_indices"}, &w.face_attr_values);
  h += "end_header\n";
  w.put_text(h);
  w.state = Impl::kBegun;
}

void PlyWriter::vertices(const VertexBatch& batch) {
  Impl& w = *impl_;
  if (w.state != Impl::kBegun) w.invalid("vertices() outside begin()/end()");
  if (w.vertices_closed) w.invalid("vertices() after faces()");
  if (batch.attributes.size() != w.vattrs.size()) {
    w.invalid("vertex batch has " + std::to_string(batch.attributes.size()) +
              " attribute arrays, the header declares " + std::to_string(w.vattrs.size()));
  }
  if (w.vertices_done + batch.count > w.vertex_count) {
    w.invalid("more vertices than the header declares (" + std::to_string(w.vertex_count) + ")");
  }
  const ScalarType pt = w.positions_double ? ScalarType::Float64 : ScalarType::Float32;
  static const std::string kAxis[3] = {"x", "y", "z"};
  const size_t record_max = 33 * w.vertex_values;
  for (size_t i = 0; i < batch.count; ++i) {
    char* start = w.room(record_max);
    char* p = start;
    for (int c = 0; c < 3; ++c) p = w.put_value(p, batch.positions[3 * i + c], pt, 0, kAxis[c]);
    for (size_t k = 0; k < w.vattrs.size(); ++k) {
      const AttributeSpec& s = w.vattrs[k];
      const double* v = batch.attributes[k] + static_cast<size_t>(s.components) * i;
      for (int c = 0; c < s.components; ++c) {
        p = w.put_value(p, v[c], s.file_type, s.normalize, s.file_names[c]);
      }
    }
    w.finish_record(start, p);
  }
  w.vertices_done += batch.count;
}

void PlyWriter::faces(const FaceBatch& batch) {
  Impl& w = *impl_;
  if (w.state != Impl::kBegun) w.invalid("faces() outside begin()/end()");
  // The vertex count is final now (a lenient reader may have delivered fewer than declared).
  w.vertices_closed = true;
  if (batch.attributes.size() != w.fattrs.size()) {
    w.invalid("face batch has " + std::to_string(batch.attributes.size()) +
              " attribute arrays, the header declares " + std::to_string(w.fattrs.size()));
  }
  if (w.faces_done + batch.count > w.face_count) {
    w.invalid("more faces than the header declares (" + std::to_string(w.face_count) + ")");
  }
  const bool fast = w.format != PlyFormat::Ascii && w.fattrs.empty() &&
                    w.count_type == ScalarType::UInt8 &&
                    (w.index_type == ScalarType::Int32 || w.index_type == ScalarType::UInt32);
  const uint64_t index_limit =
      w.index_type == ScalarType::Int32 ? uint64_t(2147483647) : uint64_t(4294967295u);
  for (size_t f = 0; f < batch.count; ++f) {
    const uint64_t* idx = batch.indices + batch.offsets[f];
    const uint64_t n = batch.offsets[f + 1] - batch.offsets[f];
    if (!Impl::fits(n, w.count_type)) {
      w.invalid("face " + std::to_string(batch.first + f) + " has " + std::to_string(n) +
                " vertices, more than list count type " + scalar_name(w.count_type) + " holds");
    }
    for (uint64_t k = 0; k < n; ++k) {
      if (idx[k] >= w.vertices_done) {
        w.invalid("face " + std::to_string(batch.first + f) + ": vertex index " +
                  std::to_string(idx[k]) + " is not below the vertex count " +
                  std::to_string(w.vertices_done));
      }
    }
    char* start = w.room(33 * (1 + n + w.face_attr_values));
    char* p = start;
    if (fast) {
      *p++ = static_cast<char>(n);
      for (uint64_t k = 0; k < n; ++k) {
        if (idx[k] > index_limit) {
          w.invalid("face " + std::to_string(batch.first + f) + ": vertex index " +
                    std::to_string(idx[k]) + " does not fit index type " +
                    scalar_name(w.index_type));
        }
        const uint32_t u = static_cast<uint32_t>(idx[k]);
        p = w.swap ? store_bits<true>(p, u) : store_bits<false>(p, u);
      }
    } else {
      p = w.put_integer(p, n, w.count_type);
      for (uint64_t k = 0; k < n; ++k) {
        if (!Impl::fits(idx[k], w.index_type)) {
          w.invalid("face " + std::to_string(batch.first + f) + ": vertex index " +
                    std::to_string(idx[k]) + " does not fit index type " +
                    scalar_name(w.index_type));
        }
        p = w.put_integer(p, idx[k], w.index_type);
      }
      for (size_t a = 0; a < w.fattrs.size(); ++a) {
        const AttributeSpec& s = w.fattrs[a];
        const double* v = batch.attributes[a] + static_cast<size_t>(s.components) * f;
        for (int c = 0; c < s.components; ++c) {
          p = w.put_value(p, v[c], s.file_type, s.normalize, s.file_names[c]);
        }
      }
    }
    w.finish_record(start, p);
  }
  w.faces_done += batch.count;
}

void PlyWriter::end(const ReadStats& /*stats*/) {
  Impl& w = *impl_;
  if (w.state != Impl::kBegun) w.invalid("end() without begin()");
  w.state = Impl::kEnded;
  w.flush();
  std::FILE* f = w.file;
  w.file = nullptr;
  auto fail = [&](const char* what) {
    const int err = errno;
    std::fclose(f);
    throw IoError(w.path + ": " + what + ": " + std::strerror(err));
  };
  if (w.vertices_done != w.vertex_count || w.faces_done != w.face_count) {
    // Fewer elements than declared (a lenient reader skipped some): rewrite the counts in
    // place, zero-padded to the declared width, so that the file stays valid.
    auto patch = [&](size_t at, size_t width, uint64_t count) {
      std::string digits = std::to_string(count);
      digits.insert(0, width - digits.size(), '0');
      if (std::fseek(f, static_cast<long>(at), SEEK_SET) != 0)
        fail("cannot seek to patch the header");
      if (std::fwrite(digits.data(), 1, digits.size(), f) != digits.size()) fail("write failed");
    };
    if (std::fflush(f) != 0) fail("write failed");
    patch(w.vertex_count_at, w.vertex_count_width, w.vertices_done);
    patch(w.face_count_at, w.face_count_width, w.faces_done);
  }
  if (std::fflush(f) != 0) fail("write failed");
  if (std::fclose(f) != 0) throw IoError(w.path + ": close failed: " + std::strerror(errno));
}
}  // namespace meshpipe
