// Chunk <-> chunk file sections (list of sections in chunk_codec.h).
#include "ooc/store/chunk_codec.h"

#include <cstring>

namespace meshpipe {

static_assert(sizeof(Vec2) == 16 && sizeof(Vec3) == 24 && sizeof(Vec4) == 32,
              "Eigen vectors must be packed doubles for the chunk codec");

namespace {

constexpr uint8_t kIndexFilter = kFilterDelta | kFilterShuffle;

const char* kind_prefix(ElementKind k) {
  switch (k) {
    case ElementKind::Vertex:
      return "vertex:";
    case ElementKind::Halfedge:
      return "halfedge:";
    case ElementKind::Edge:
      return "edge:";
    case ElementKind::Face:
      return "face:";
  }
  return "?:";
}

PropertyContainer& container(HalfedgeMesh& m, ElementKind k) {
  switch (k) {
    case ElementKind::Vertex:
      return m.vertex_property_container();
    case ElementKind::Halfedge:
      return m.halfedge_property_container();
    case ElementKind::Edge:
      return m.edge_property_container();
    default:
      return m.face_property_container();
  }
}
const PropertyContainer& container(const HalfedgeMesh& m, ElementKind k) {
  return container(const_cast<HalfedgeMesh&>(m), k);
}

/// Scalar type and component count of a property type.
bool property_layout(PropertyType t, SectionType* st, uint8_t* comps) {
  switch (t) {
    case PropertyType::Int:
      *st = SectionType::I32, *comps = 1;
      return true;
    case PropertyType::Float:
      *st = SectionType::F32, *comps = 1;
      return true;
    case PropertyType::Double:
      *st = SectionType::F64, *comps = 1;
      return true;
    case PropertyType::Vec2:
      *st = SectionType::F64, *comps = 2;
      return true;
    case PropertyType::Vec3:
      *st = SectionType::F64, *comps = 3;
      return true;
    case PropertyType::Vec4:
      *st = SectionType::F64, *comps = 4;
      return true;
    default:
      return false;
  }
}

template <class T>
void encode_property(ChunkFileWriter& w, const std::string& section, const BasePropertyArray& base,
                     SectionType st, uint8_t comps) {
  auto& a = static_cast<const PropertyArray<T>&>(base);
  const T& def = a.default_value();
  std::string aux(reinterpret_cast<const char*>(&def), sizeof(T));
  w.add(section, st, comps, a.vector().data(), a.vector().size(), kFilterShuffle, aux);
}

template <class T>
void decode_property(const ChunkFileReader& r, const SectionInfo& s, const std::string& name,
                     PropertyContainer& c, size_t n) {
  if (s.count != n)
    r.fail(s.name, "property has " + std::to_string(s.count) + " values for " + std::to_string(n) +
                       " elements");
  if (s.aux.size() != sizeof(T)) r.fail(s.name, "property default value has the wrong size");
  T def;
  std::memcpy(static_cast<void*>(&def), s.aux.data(), sizeof(T));
  if (c.find(name)) r.fail(s.name, "property is stored twice");
  auto a = c.add<T>(name, def);
  r.read_into(s, a->vector().data());
}

/// True if every coordinate survives a trip through float32 (NaNs never do: their payload
/// is kept in float64). The float goes through a volatile: GCC 12.2 at -O2 was seen to fold
/// (double)(float)x into x when its SLP vectorizer pairs such conversions.
bool is_float_exact(const HugeVector<Vec3>& p) {
  for (const Vec3& v : p)
    for (int k = 0; k < 3; ++k) {
      volatile float f = static_cast<float>(v[k]);
      if (static_cast<double>(f) != v[k]) return false;
    }
  return true;
}

}  // namespace

std::string property_section_name(ElementKind kind, const std::string& name) {
  return kind_prefix(kind) + name;
}

size_t Chunk::memory_bytes() const {
  auto cap = [](const auto& v) { return v.capacity() * sizeof(v[0]); };
  return sizeof(Chunk) + mesh.memory_bytes() + cap(global_ids) + cap(seams.vertex_local) +
         cap(seams.vertex_global) + cap(seams.vertex_owner) + cap(seams.copy_offsets) +
         cap(seams.copy_chunks) + cap(seams.border_halfedge) + cap(seams.twin_chunk) +
         cap(seams.twin_halfedge);
}

std::vector<uint8_t> encode_chunk(const Chunk& chunk, uint64_t* raw_bytes) {
  const HalfedgeMesh& m = chunk.mesh;
  if (m.has_garbage())
    throw InvalidArgument("encode chunk " + std::to_string(chunk.id) +
                          ": the mesh has deleted elements; collect garbage first");
  if (chunk.global_ids.size() != m.vertices_size())
    throw InvalidArgument("encode chunk " + std::to_string(chunk.id) + ": " +
                          std::to_string(chunk.global_ids.size()) + " global ids for " +
                          std::to_string(m.vertices_size()) + " vertices");
  // Check the property types before doing any work.
  const ElementKind kinds[4] = {ElementKind::Vertex, ElementKind::Halfedge, ElementKind::Edge,
                                ElementKind::Face};
  for (ElementKind k : kinds)
    for (auto& a : container(m, k).arrays()) {
      if (a->name().compare(0, 3, "mp:") == 0) continue;
      SectionType st{};
      uint8_t comps = 0;
      if (!property_layout(a->type(), &st, &comps))
        throw InvalidArgument("encode chunk " + std::to_string(chunk.id) + ": " + kind_prefix(k) +
                              a->name() +
                              " has a type the store cannot hold (use int, float, double, "
                              "Vec2, Vec3 or Vec4)");
    }

  ChunkFileWriter w(chunk.id);
  const uint64_t meta[4] = {m.precision() == Precision::Float64 ? 1u : 0u, m.vertices_size(),
                            m.halfedges_size(), m.faces_size()};
  w.add("meta", SectionType::U64, 1, meta, 4);

  const auto& pos = m.positions();
  if (m.precision() == Precision::Float32 && is_float_exact(pos)) {
    std::vector<float> f(pos.size() * 3);
    for (size_t i = 0; i < pos.size(); ++i)
      for (int k = 0; k < 3; ++k) f[3 * i + k] = static_cast<float>(pos[i][k]);
    w.add("positions", SectionType::F32, 3, f.data(), pos.size(), kFilterShuffle);
  } else {
    w.add("positions", SectionType::F64, 3, pos.data(), pos.size(), kFilterShuffle);
  }

  {
    MeshConnectivity c = m.export_connectivity();
    w.add_array("vertex_halfedge", SectionType::U32, c.vertex_halfedge, kIndexFilter);
    w.add_array("halfedge_to", SectionType::U32, c.halfedge_vertex, kIndexFilter);
    w.add_array("halfedge_next", SectionType::U32, c.halfedge_next, kIndexFilter);
    w.add_array("halfedge_face", SectionType::U32, c.halfedge_face, kIndexFilter);
    w.add_array("face_halfedge", SectionType::U32, c.face_halfedge, kIndexFilter);
  }
  w.add_array("global_ids", SectionType::U64, chunk.global_ids, kIndexFilter);

  const SeamTable& s = chunk.seams;
  w.add_array("seams.vertex_local", SectionType::U32, s.vertex_local, kFilterDelta);
  w.add_array("seams.vertex_global", SectionType::U64, s.vertex_global, kFilterDelta);
  w.add_array("seams.vertex_owner", SectionType::U32, s.vertex_owner);
  w.add_array("seams.copy_offsets", SectionType::U32, s.copy_offsets, kFilterDelta);
  w.add_array("seams.copy_chunks", SectionType::U32, s.copy_chunks);
  w.add_array("seams.border_halfedge", SectionType::U32, s.border_halfedge, kFilterDelta);
  w.add_array("seams.twin_chunk", SectionType::U32, s.twin_chunk);
  w.add_array("seams.twin_halfedge", SectionType::U32, s.twin_halfedge, kFilterDelta);

  for (ElementKind k : kinds)
    for (auto& a : container(m, k).arrays()) {
      if (a->name().compare(0, 3, "mp:") == 0) continue;
      SectionType st{};
      uint8_t comps = 0;
      property_layout(a->type(), &st, &comps);
      const std::string name = property_section_name(k, a->name());
      visit_property_type(a->type(),
                          [&](auto v) { encode_property<decltype(v)>(w, name, *a, st, comps); });
    }

  const std::string meta_json = file_metadata_to_json(m.metadata());
  static const std::string default_json = file_metadata_to_json(FileMetadata{});
  if (meta_json != default_json)
    w.add("metadata", SectionType::Bytes, 1, meta_json.data(), meta_json.size());

  if (raw_bytes) *raw_bytes = w.raw_bytes();
  return w.finish();
}

Chunk decode_chunk(std::vector<uint8_t> bytes, const std::string& file, uint32_t chunk_id) {
  ChunkFileReader r(std::move(bytes), file, chunk_id);
  return decode_chunk(r);
}

Chunk decode_chunk(const ChunkFileReader& r) {
  Chunk chunk(r.chunk_id());
  HalfedgeMesh& m = chunk.mesh;

  auto meta = r.read_array<uint64_t>("meta", SectionType::U64, 1, 4);
  if (meta[0] > 1) r.fail("meta", "unknown precision " + std::to_string(meta[0]));
  const uint64_t nv = meta[1], nh = meta[2], nf = meta[3];
  if (nv >= Handle::kInvalidIndex || nh >= Handle::kInvalidIndex || nf >= Handle::kInvalidIndex ||
      nh % 2 != 0)
    r.fail("meta", "element counts out of range");
  m.set_precision(meta[0] ? Precision::Float64 : Precision::Float32);

  {
    MeshConnectivity c;
    c.vertex_halfedge = r.read_array<uint32_t>("vertex_halfedge", SectionType::U32, 1, nv);
    c.halfedge_vertex = r.read_array<uint32_t>("halfedge_to", SectionType::U32, 1, nh);
    c.halfedge_next = r.read_array<uint32_t>("halfedge_next", SectionType::U32, 1, nh);
    c.halfedge_face = r.read_array<uint32_t>("halfedge_face", SectionType::U32, 1, nh);
    c.face_halfedge = r.read_array<uint32_t>("face_halfedge", SectionType::U32, 1, nf);
    try {
      m.import_connectivity(c);
    } catch (const InvalidArgument& e) {
      r.fail("connectivity", e.what());
    }
  }

  {
    const SectionInfo* ps = r.find("positions");
    if (!ps) r.fail("positions", "section is missing");
    auto& pos = m.positions();
    if (ps->type == SectionType::F32) {
      r.require("positions", SectionType::F32, 3, nv);
      std::vector<float> f(nv * 3);
      r.read_into(*ps, f.data());
      for (size_t i = 0; i < nv; ++i) pos[i] = Vec3(f[3 * i], f[3 * i + 1], f[3 * i + 2]);
    } else {
      r.require("positions", SectionType::F64, 3, nv, sizeof(Vec3));
      r.read_into(*ps, pos.data());
    }
  }

  chunk.global_ids = r.read_array<uint64_t>("global_ids", SectionType::U64, 1, nv);

  SeamTable& s = chunk.seams;
  s.vertex_local = r.read_array<uint32_t>("seams.vertex_local", SectionType::U32);
  const uint64_t ns = s.vertex_local.size();
  s.vertex_global = r.read_array<uint64_t>("seams.vertex_global", SectionType::U64, 1, ns);
  s.vertex_owner = r.read_array<uint32_t>("seams.vertex_owner", SectionType::U32, 1, ns);
  s.copy_offsets = r.read_array<uint32_t>("seams.copy_offsets", SectionType::U32, 1, ns + 1);
  s.copy_chunks = r.read_array<uint32_t>("seams.copy_chunks", SectionType::U32);
  if (s.copy_offsets[0] != 0 || s.copy_offsets[ns] != s.copy_chunks.size())
    r.fail("seams.copy_offsets", "offsets do not span the copy list");
  for (uint64_t i = 0; i < ns; ++i)
    if (s.copy_offsets[i] > s.copy_offsets[i + 1])
      r.fail("seams.copy_offsets", "offsets decrease at seam vertex " + std::to_string(i));
  s.border_halfedge = r.read_array<uint32_t>("seams.border_halfedge", SectionType::U32);
  const uint64_t nb = s.border_halfedge.size();
  s.twin_chunk = r.read_array<uint32_t>("seams.twin_chunk", SectionType::U32, 1, nb);
  s.twin_halfedge = r.read_array<uint32_t>("seams.twin_halfedge", SectionType::U32, 1, nb);
  // Local indices out of the mesh would be used as array indices (sortedness and the links to
  // other chunks are verify_store's to check).
  for (uint64_t i = 0; i < ns; ++i)
    if (s.vertex_local[i] >= nv)
      r.fail("seams.vertex_local", "seam vertex " + std::to_string(i) + " is local vertex " +
                                       std::to_string(s.vertex_local[i]) + " of " +
                                       std::to_string(nv));
  for (uint64_t i = 0; i < nb; ++i)
    if (s.border_halfedge[i] >= nh)
      r.fail("seams.border_halfedge",
             "border halfedge " + std::to_string(i) + " is local halfedge " +
                 std::to_string(s.border_halfedge[i]) + " of " + std::to_string(nh));

  for (const SectionInfo& sec : r.sections()) {
    const size_t colon = sec.name.find(':');
    if (colon == std::string::npos) continue;
    const std::string prefix = sec.name.substr(0, colon + 1), name = sec.name.substr(colon + 1);
    ElementKind kind;
    size_t n;
    if (prefix == "vertex:")
      kind = ElementKind::Vertex, n = nv;
    else if (prefix == "halfedge:")
      kind = ElementKind::Halfedge, n = nh;
    else if (prefix == "edge:")
      kind = ElementKind::Edge, n = nh / 2;
    else if (prefix == "face:")
      kind = ElementKind::Face, n = nf;
    else
      continue;  // a section of a later minor addition: ignored
    if (name.empty() || name.compare(0, 3, "mp:") == 0)
      r.fail(sec.name, "bad property name '" + name + "'");
    PropertyContainer& c = container(m, kind);
    const SectionType t = sec.type;
    const uint8_t k = sec.components;
    if (t == SectionType::I32 && k == 1)
      decode_property<int32_t>(r, sec, name, c, n);
    else if (t == SectionType::F32 && k == 1)
      decode_property<float>(r, sec, name, c, n);
    else if (t == SectionType::F64 && k == 1)
      decode_property<double>(r, sec, name, c, n);
    else if (t == SectionType::F64 && k == 2)
      decode_property<Vec2>(r, sec, name, c, n);
    else if (t == SectionType::F64 && k == 3)
      decode_property<Vec3>(r, sec, name, c, n);
    else if (t == SectionType::F64 && k == 4)
      decode_property<Vec4>(r, sec, name, c, n);
    else
      r.fail(sec.name, "property has an unknown type");
  }

  if (const SectionInfo* ms = r.find("metadata")) {
    std::vector<uint8_t> text = r.read(*ms);
    try {
      m.metadata() = file_metadata_from_json(std::string(text.begin(), text.end()), r.file());
    } catch (const FormatError& e) {
      r.fail("metadata", e.what());
    }
  }
  return chunk;
}

ChunkInfo chunk_info(const Chunk& chunk) {
  const HalfedgeMesh& m = chunk.mesh;
  const SeamTable& s = chunk.seams;
  ChunkInfo info;
  info.id = chunk.id;
  info.bounds = m.bounds();
  info.vertices = m.n_vertices();
  info.faces = m.n_faces();
  info.edges = m.n_edges();
  info.seam_vertices = s.n_seam_vertices();
  info.border_halfedges = s.n_border_halfedges();
  uint64_t foreign = 0;
  for (size_t i = 0; i < s.n_seam_vertices(); ++i) {
    const uint32_t v = s.vertex_local[i];
    if (s.vertex_owner[i] != chunk.id && v < m.vertices_size() && !m.is_deleted(m.vertex_handle(v)))
      ++foreign;
  }
  info.owned_vertices = info.vertices - std::min<uint64_t>(foreign, info.vertices);
  // Border edges count in the lower chunk id; true boundary edges are boundary edges that
  // are not on a seam.
  std::vector<uint8_t> border_edge(m.edges_size(), 0);  // 1 = owned here, 2 = not
  for (size_t i = 0; i < s.n_border_halfedges(); ++i) {
    const uint32_t e = s.border_halfedge[i] >> 1;
    if (e < border_edge.size()) border_edge[e] = s.twin_chunk[i] > chunk.id ? 1 : 2;
  }
  for (Edge e : m.edges()) {
    const uint8_t b = border_edge[e.idx()];
    if (b != 2) ++info.owned_edges;
    if (b == 0 && m.is_boundary(e)) ++info.boundary_edges;
  }
  return info;
}

}  // namespace meshpipe
