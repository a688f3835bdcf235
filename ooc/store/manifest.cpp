// manifest.json <-> Manifest, with nlohmann/json. Doubles are written with the shortest
// representation that reads back to the same bits; non-finite doubles (an empty bounding box
// holds infinities) are written as the strings "inf", "-inf" and "nan".
#include "ooc/store/manifest.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "core/error.h"

namespace meshpipe {

// Insertion-ordered objects: manifest.json reads top-down (format_version first).
using json = nlohmann::ordered_json;

namespace {

// ------------------------------------------------------------------ writing

json num(double d) {
  if (std::isnan(d)) return "nan";
  if (std::isinf(d)) return d > 0 ? "inf" : "-inf";
  return d;
}
json vec3(const Vec3& v) {
  return json::array({num(v[0]), num(v[1]), num(v[2])});
}
json bbox(const BBox& b) {
  return {{"min", vec3(b.min)}, {"max", vec3(b.max)}};
}
std::string hex64(uint64_t v) {
  static const char* d = "0123456789abcdef";
  std::string s(16, '0');
  for (int i = 15; i >= 0; --i, v >>= 4) s[i] = d[v & 15];
  return s;
}
const char* precision_name(Precision p) {
  return p == Precision::Float64 ? "float64" : "float32";
}
const char* kind_name(ElementKind k) {
  switch (k) {
    case ElementKind::Vertex:
      return "vertex";
    case ElementKind::Halfedge:
      return "halfedge";
    case ElementKind::Edge:
      return "edge";
    case ElementKind::Face:
      return "face";
  }
  return "vertex";
}

json attributes(const std::vector<AttributeSpec>& v) {
  json a = json::array();
  for (auto& s : v)
    a.push_back({{"name", s.name},
                 {"components", s.components},
                 {"file_type", scalar_name(s.file_type)},
                 {"file_names", s.file_names},
                 {"normalize", num(s.normalize)}});
  return a;
}

json metadata(const FileMetadata& m) {
  return {{"comments", m.comments},
          {"obj_info", m.obj_info},
          {"mtllibs", m.mtllibs},
          {"materials", m.materials},
          {"stl_header", m.stl_header},
          {"source_format", m.source_format},
          {"face_count_type", scalar_name(m.face_count_type)},
          {"face_index_type", scalar_name(m.face_index_type)},
          {"vertex_attributes", attributes(m.vertex_attributes)},
          {"face_attributes", attributes(m.face_attributes)},
          {"corner_attributes", attributes(m.corner_attributes)}};
}

// ------------------------------------------------------------------ reading

/// A JSON value with its path ("chunks[3].file") for messages.
struct Node {
  const json& j;
  std::string path;
  const std::string& where;

  [[noreturn]] void fail(const std::string& what) const {
    throw FormatError(where, "",
                      (path.empty() ? std::string("manifest") : "'" + path + "'") + ": " + what);
  }
  Node operator[](const char* key) const {
    if (!j.is_object()) fail("is not an object");
    auto it = j.find(key);
    std::string p = path.empty() ? key : path + "." + key;
    if (it == j.end()) throw FormatError(where, "", "missing key '" + p + "'");
    return Node{*it, p, where};
  }
  Node at(size_t i) const { return Node{j[i], path + "[" + std::to_string(i) + "]", where}; }
  size_t size() const {
    if (!j.is_array()) fail("is not an array");
    return j.size();
  }
  uint64_t u64() const {
    if (!j.is_number_unsigned()) {
      if (j.is_number_integer() && j.get<int64_t>() >= 0) return j.get<uint64_t>();
      fail("is not a non-negative integer");
    }
    return j.get<uint64_t>();
  }
  uint32_t u32() const {
    uint64_t v = u64();
    if (v > 0xffffffffu) fail("is out of range");
    return static_cast<uint32_t>(v);
  }
  int64_t i64() const {
    if (!j.is_number_integer()) fail("is not an integer");
    if (j.is_number_unsigned() && j.get<uint64_t>() > uint64_t(INT64_MAX)) fail("is out of range");
    return j.get<int64_t>();
  }
  int32_t i32() const {
    int64_t v = i64();
    if (v < INT32_MIN || v > INT32_MAX) fail("is out of range");
    return static_cast<int32_t>(v);
  }
  double dbl() const {
    if (j.is_number()) return j.get<double>();
    if (j.is_string()) {
      const std::string& s = j.get_ref<const std::string&>();
      if (s == "inf") return INFINITY;
      if (s == "-inf") return -INFINITY;
      if (s == "nan") return NAN;
    }
    fail("is not a number");
  }
  std::string str() const {
    if (!j.is_string()) fail("is not a string");
    return j.get<std::string>();
  }
  std::vector<std::string> strings() const {
    std::vector<std::string> out(size());
    for (size_t i = 0; i < out.size(); ++i) out[i] = at(i).str();
    return out;
  }
  Vec3 vec3() const {
    if (size() != 3) fail("must have 3 numbers");
    return Vec3(at(0).dbl(), at(1).dbl(), at(2).dbl());
  }
  BBox bbox() const {
    BBox b;
    b.min = (*this)["min"].vec3();
    b.max = (*this)["max"].vec3();
    return b;
  }
  ScalarType scalar() const {
    const std::string s = str();
    for (int t = 0; t <= static_cast<int>(ScalarType::Float64); ++t)
      if (s == scalar_name(static_cast<ScalarType>(t))) return static_cast<ScalarType>(t);
    fail("unknown scalar type '" + s + "'");
  }
  Precision precision() const {
    const std::string s = str();
    if (s == "float32") return Precision::Float32;
    if (s == "float64") return Precision::Float64;
    fail("unknown precision '" + s + "' (float32 or float64)");
  }
  ElementKind kind() const {
    const std::string s = str();
    for (int k = 0; k <= static_cast<int>(ElementKind::Face); ++k)
      if (s == kind_name(static_cast<ElementKind>(k))) return static_cast<ElementKind>(k);
    fail("unknown element kind '" + s + "'");
  }
  PropertyType property_type() const {
    const std::string s = str();
    for (int t = 0; t < static_cast<int>(PropertyType::Other); ++t)
      if (s == property_type_name(static_cast<PropertyType>(t)))
        return static_cast<PropertyType>(t);
    fail("unknown property type '" + s + "'");
  }
  uint64_t hex() const {
    const std::string s = str();
    if (s.empty() || s.size() > 16) fail("is not a 64-bit hex number");
    uint64_t v = 0;
    for (char c : s) {
      int d = (c >= '0' && c <= '9')   ? c - '0'
              : (c >= 'a' && c <= 'f') ? c - 'a' + 10
              : (c >= 'A' && c <= 'F') ? c - 'A' + 10
                                       : -1;
      if (d < 0) fail("is not a 64-bit hex number");
      v = (v << 4) | static_cast<uint64_t>(d);
    }
    return v;
  }
};

std::vector<AttributeSpec> read_attributes(const Node& n) {
  std::vector<AttributeSpec> out(n.size());
  for (size_t i = 0; i < out.size(); ++i) {
    Node a = n.at(i);
    out[i].name = a["name"].str();
    out[i].components = a["components"].i32();
    if (out[i].components < 1 || out[i].components > 4) a["components"].fail("must be 1 to 4");
    out[i].file_type = a["file_type"].scalar();
    out[i].file_names = a["file_names"].strings();
    out[i].normalize = a["normalize"].dbl();
  }
  return out;
}

FileMetadata read_metadata(const Node& n) {
  FileMetadata m;
  m.comments = n["comments"].strings();
  m.obj_info = n["obj_info"].strings();
  m.mtllibs = n["mtllibs"].strings();
  m.materials = n["materials"].strings();
  m.stl_header = n["stl_header"].str();
  m.source_format = n["source_format"].str();
  m.face_count_type = n["face_count_type"].scalar();
  m.face_index_type = n["face_index_type"].scalar();
  m.vertex_attributes = read_attributes(n["vertex_attributes"]);
  m.face_attributes = read_attributes(n["face_attributes"]);
  m.corner_attributes = read_attributes(n["corner_attributes"]);
  return m;
}

/// A SAX handler that only keeps where parsing failed.
struct ErrorPlace : nlohmann::json_sax<json> {
  size_t byte = 0;
  bool null() override { return true; }
  bool boolean(bool) override { return true; }
  bool number_integer(number_integer_t) override { return true; }
  bool number_unsigned(number_unsigned_t) override { return true; }
  bool number_float(number_float_t, const string_t&) override { return true; }
  bool string(string_t&) override { return true; }
  bool binary(binary_t&) override { return true; }
  bool start_object(size_t) override { return true; }
  bool key(string_t&) override { return true; }
  bool end_object() override { return true; }
  bool start_array(size_t) override { return true; }
  bool end_array() override { return true; }
  bool parse_error(size_t position, const std::string&, const json::exception&) override {
    byte = position;
    return false;
  }
};

json parse(const std::string& text, const std::string& where) {
  try {
    return json::parse(text);
  } catch (const json::exception& e) {
    // A syntax error (parse_error) carries its byte offset, a number too large for a double
    // (out_of_range 406) does not: the SAX parser reports both with their offset.
    ErrorPlace place;
    json::sax_parse(text, &place);
    throw FormatError(where, byte_at(place.byte), std::string("not valid JSON: ") + e.what());
  }
}

}  // namespace

std::string file_metadata_to_json(const FileMetadata& m) {
  return metadata(m).dump();
}

FileMetadata file_metadata_from_json(const std::string& text, const std::string& where) {
  json j = parse(text, where);
  return read_metadata(Node{j, "", where});
}

std::string manifest_to_json(const Manifest& m) {
  json j;
  j["format_version"] = m.format_version;
  j["generation"] = m.generation;
  j["precision"] = precision_name(m.precision);
  j["bbox"] = bbox(m.bbox);
  j["vertices"] = m.vertices;
  j["faces"] = m.faces;
  j["edges"] = m.edges;
  j["boundary_edges"] = m.boundary_edges;
  j["seam_vertices"] = m.seam_vertices;
  j["source"] = metadata(m.source);
  j["import_report"] = json::object();
  for (auto& [k, v] : m.import_report) j["import_report"][k] = v;
  json part = json::array();
  for (auto& n : m.partition)
    part.push_back({{"axis", n.axis},
                    {"split", num(n.split)},
                    {"left", n.left},
                    {"right", n.right},
                    {"chunk", n.chunk}});
  j["partition"] = part;
  auto chunk_json = [&](const ChunkInfo& c) -> json {
    return {{"id", c.id},
            {"file", c.file},
            {"file_bytes", c.file_bytes},
            {"raw_bytes", c.raw_bytes},
            {"checksum", hex64(c.checksum)},
            {"bounds", bbox(c.bounds)},
            {"vertices", c.vertices},
            {"owned_vertices", c.owned_vertices},
            {"faces", c.faces},
            {"edges", c.edges},
            {"owned_edges", c.owned_edges},
            {"boundary_edges", c.boundary_edges},
            {"seam_vertices", c.seam_vertices},
            {"border_halfedges", c.border_halfedges}};
  };
  json chunks = json::array();
  for (auto& c : m.chunks) chunks.push_back(chunk_json(c));
  j["chunks"] = chunks;
  json props = json::array();
  for (auto& p : m.properties)
    props.push_back(
        {{"kind", kind_name(p.kind)}, {"name", p.name}, {"type", property_type_name(p.type)}});
  j["properties"] = props;
  json sels = json::array();
  for (auto& x : m.selections)
    sels.push_back({{"name", x.name},
                    {"kind", kind_name(x.kind)},
                    {"file", x.file},
                    {"bytes", x.bytes},
                    {"checksum", x.checksum}});
  j["selections"] = sels;
  if (!m.lod.empty()) {  // (absent when there is none: stores without levels read as before)
    json levels = json::array();
    for (auto& l : m.lod) {
      json cs = json::array();
      for (auto& c : l.chunks) cs.push_back(chunk_json(c));
      json ce = json::array();
      for (double e : l.chunk_error) ce.push_back(num(e));
      levels.push_back({{"faces", l.faces},
                        {"vertices", l.vertices},
                        {"error", num(l.error)},
                        {"chunks", cs},
                        {"chunk_error", ce},
                        {"parent", l.parent}});
    }
    j["lod"] = levels;
  }
  return j.dump(1, '\t') + "\n";
}

Manifest manifest_from_json(const std::string& text, const std::string& where) {
  json j = parse(text, where);
  Node root{j, "", where};
  if (!j.is_object()) root.fail("is not a JSON object");
  Manifest m;
  m.format_version = root["format_version"].i32();
  if (m.format_version > kStoreFormatVersion)
    throw FormatError(where, "",
                      "store format version " + std::to_string(m.format_version) +
                          " is newer than this MeshPipe (reads up to " +
                          std::to_string(kStoreFormatVersion) + "); upgrade MeshPipe");
  if (m.format_version < 1)
    throw FormatError(where, "", "bad store format version " + std::to_string(m.format_version));
  m.generation = root["generation"].u64();
  m.precision = root["precision"].precision();
  m.bbox = root["bbox"].bbox();
  m.vertices = root["vertices"].u64();
  m.faces = root["faces"].u64();
  m.edges = root["edges"].u64();
  m.boundary_edges = root["boundary_edges"].u64();
  m.seam_vertices = root["seam_vertices"].u64();
  m.source = read_metadata(root["source"]);
  {
    Node r = root["import_report"];
    if (!r.j.is_object()) r.fail("is not an object");
    for (auto it = r.j.begin(); it != r.j.end(); ++it)
      m.import_report[it.key()] = Node{it.value(), r.path + "." + it.key(), where}.u64();
  }
  {
    Node p = root["partition"];
    m.partition.resize(p.size());
    for (size_t i = 0; i < m.partition.size(); ++i) {
      Node n = p.at(i);
      PartitionNode& d = m.partition[i];
      d.axis = n["axis"].i32();
      d.split = n["split"].dbl();
      d.left = n["left"].i32();
      d.right = n["right"].i32();
      d.chunk = n["chunk"].i32();
    }
  }
  auto read_chunk_info = [&](const Node& n, ChunkInfo& c) {
    c.id = n["id"].u32();
    c.file = n["file"].str();
    c.file_bytes = n["file_bytes"].u64();
    c.raw_bytes = n["raw_bytes"].u64();
    c.checksum = n["checksum"].hex();
    c.bounds = n["bounds"].bbox();
    c.vertices = n["vertices"].u64();
    c.owned_vertices = n["owned_vertices"].u64();
    c.faces = n["faces"].u64();
    c.edges = n["edges"].u64();
    c.owned_edges = n["owned_edges"].u64();
    c.boundary_edges = n["boundary_edges"].u64();
    c.seam_vertices = n["seam_vertices"].u64();
    c.border_halfedges = n["border_halfedges"].u64();
  };
  {
    Node cs = root["chunks"];
    m.chunks.resize(cs.size());
    for (size_t i = 0; i < m.chunks.size(); ++i) read_chunk_info(cs.at(i), m.chunks[i]);
  }
  {
    Node ps = root["properties"];
    m.properties.resize(ps.size());
    for (size_t i = 0; i < m.properties.size(); ++i) {
      Node n = ps.at(i);
      m.properties[i].kind = n["kind"].kind();
      m.properties[i].name = n["name"].str();
      m.properties[i].type = n["type"].property_type();
    }
  }
  {
    Node ss = root["selections"];
    m.selections.resize(ss.size());
    for (size_t i = 0; i < m.selections.size(); ++i) {
      Node n = ss.at(i);
      m.selections[i].name = n["name"].str();
      m.selections[i].kind = n["kind"].kind();
      m.selections[i].file = n["file"].str();
      m.selections[i].bytes = n["bytes"].u64();
      m.selections[i].checksum = n["checksum"].u64();
    }
  }
  if (j.contains("lod")) {
    Node ls = root["lod"];
    m.lod.resize(ls.size());
    for (size_t k = 0; k < m.lod.size(); ++k) {
      Node n = ls.at(k);
      LodLevel& l = m.lod[k];
      l.faces = n["faces"].u64();
      l.vertices = n["vertices"].u64();
      l.error = n["error"].dbl();
      Node cs = n["chunks"];
      l.chunks.resize(cs.size());
      for (size_t i = 0; i < l.chunks.size(); ++i) read_chunk_info(cs.at(i), l.chunks[i]);
      Node es = n["chunk_error"];
      l.chunk_error.resize(es.size());
      for (size_t i = 0; i < l.chunk_error.size(); ++i) l.chunk_error[i] = es.at(i).dbl();
      if (l.chunk_error.size() != l.chunks.size())
        es.fail("has " + std::to_string(l.chunk_error.size()) + " entries for " +
                std::to_string(l.chunks.size()) + " chunks");
      Node ps = n["parent"];
      l.parent.resize(ps.size());
      for (size_t i = 0; i < l.parent.size(); ++i) l.parent[i] = ps.at(i).u32();
    }
    // a hierarchy that does not hang together is a damaged manifest
    for (size_t k = 0; k < m.lod.size(); ++k) {
      const LodLevel& l = m.lod[k];
      const bool last = k + 1 == m.lod.size();
      if (l.parent.size() != (last ? 0 : l.chunks.size()))
        ls.at(k).fail("has " + std::to_string(l.parent.size()) + " parents for " +
                      std::to_string(l.chunks.size()) + " chunks");
      for (uint32_t p : l.parent)
        if (p >= m.lod[k + 1].chunks.size())
          ls.at(k).fail("names parent " + std::to_string(p) + " of " +
                        std::to_string(m.lod[k + 1].chunks.size()) + " chunks");
    }
  }
  return m;
}

}  // namespace meshpipe
