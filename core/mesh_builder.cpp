#include "core/mesh_builder.h"

#include "core/huge_alloc.h"

#include <cmath>
#include <limits>

namespace meshpipe {

namespace {

/// Creates the property an attribute maps to (see mesh_builder.h) in `c`.
std::shared_ptr<BasePropertyArray> add_attribute_property(PropertyContainer& c,
                                                          const AttributeSpec& s) {
  std::string name = s.name;
  for (int k = 2; c.find(name); ++k) name = s.name + "_" + std::to_string(k);
  switch (s.components) {
    case 1:
      if (is_integer(s.file_type)) return c.add<int32_t>(name, 0);
      if (s.file_type == ScalarType::Float32) return c.add<float>(name, 0.f);
      return c.add<double>(name, 0.0);
    case 2:
      return c.add<Vec2>(name, Vec2::Zero());
    case 3:
      return c.add<Vec3>(name, Vec3::Zero());
    case 4:
      return c.add<Vec4>(name, Vec4::Zero());
    default:
      throw InvalidArgument("attribute '" + s.name + "' has " + std::to_string(s.components) +
                            " components (1 to 4 supported)");
  }
}

/// Number of doubles one element of a user-visible property takes, 0 for other types.
int property_components(const BasePropertyArray& a) {
  switch (a.type()) {
    case PropertyType::Int:
    case PropertyType::Float:
    case PropertyType::Double:
      return 1;
    case PropertyType::Vec2:
      return 2;
    case PropertyType::Vec3:
      return 3;
    case PropertyType::Vec4:
      return 4;
    default:
      return 0;
  }
}

void store_value(BasePropertyArray& a, size_t i, const double* v) {
  switch (a.type()) {
    case PropertyType::Int:
      // UInt32 columns keep their bit pattern in the int32 property.
      static_cast<PropertyArray<int32_t>&>(a).vector()[i] =
          static_cast<int32_t>(static_cast<int64_t>(v[0]));
      break;
    case PropertyType::Float:
      static_cast<PropertyArray<float>&>(a).vector()[i] = static_cast<float>(v[0]);
      break;
    case PropertyType::Double:
      static_cast<PropertyArray<double>&>(a).vector()[i] = v[0];
      break;
    case PropertyType::Vec2:
      static_cast<PropertyArray<Vec2>&>(a).vector()[i] = Vec2(v[0], v[1]);
      break;
    case PropertyType::Vec3:
      static_cast<PropertyArray<Vec3>&>(a).vector()[i] = Vec3(v[0], v[1], v[2]);
      break;
    case PropertyType::Vec4:
      static_cast<PropertyArray<Vec4>&>(a).vector()[i] = Vec4(v[0], v[1], v[2], v[3]);
      break;
    default:
      break;
  }
}

void load_value(const BasePropertyArray& a, size_t i, double* v, ScalarType file_type) {
  switch (a.type()) {
    case PropertyType::Int: {
      int32_t x = static_cast<const PropertyArray<int32_t>&>(a).vector()[i];
      v[0] = file_type == ScalarType::UInt32 ? double(static_cast<uint32_t>(x)) : double(x);
      break;
    }
    case PropertyType::Float:
      v[0] = static_cast<const PropertyArray<float>&>(a).vector()[i];
      break;
    case PropertyType::Double:
      v[0] = static_cast<const PropertyArray<double>&>(a).vector()[i];
      break;
    case PropertyType::Vec2: {
      const Vec2& x = static_cast<const PropertyArray<Vec2>&>(a).vector()[i];
      v[0] = x[0], v[1] = x[1];
      break;
    }
    case PropertyType::Vec3: {
      const Vec3& x = static_cast<const PropertyArray<Vec3>&>(a).vector()[i];
      v[0] = x[0], v[1] = x[1], v[2] = x[2];
      break;
    }
    case PropertyType::Vec4: {
      const Vec4& x = static_cast<const PropertyArray<Vec4>&>(a).vector()[i];
      v[0] = x[0], v[1] = x[1], v[2] = x[2], v[3] = x[3];
      break;
    }
    default:
      break;
  }
}

/// Default file layout for a property that did not come from a file.
AttributeSpec default_spec(const BasePropertyArray& a) {
  AttributeSpec s;
  s.name = a.name();
  s.components = property_components(a);
  s.file_type = a.type() == PropertyType::Int      ? ScalarType::Int32
                : a.type() == PropertyType::Double ? ScalarType::Float64
                                                   : ScalarType::Float32;
  static const char* xyzw[] = {"x", "y", "z", "w"};
  if (s.components == 1) {
    s.file_names = {s.name};
  } else if (s.name == "normal" && s.components == 3) {
    s.file_names = {"nx", "ny", "nz"};
  } else if (s.name == "color" && s.components >= 3) {
    s.file_names = {"red", "green", "blue"};
    if (s.components == 4) s.file_names.push_back("alpha");
    s.file_type = ScalarType::UInt8;
    s.normalize = 255.0;
  } else if (s.name == "texcoord" && s.components == 2) {
    s.file_names = {"s", "t"};
  } else {
    for (int k = 0; k < s.components; ++k) s.file_names.push_back(s.name + "_" + xyzw[k]);
  }
  return s;
}

/// The attributes emitted for one element kind: layouts from the file first, then the rest.
std::vector<std::pair<AttributeSpec, std::shared_ptr<BasePropertyArray>>> emitted(
    const std::vector<AttributeSpec>& layout, const PropertyContainer& c,
    const std::vector<std::string>& user, bool include_new) {
  std::vector<std::pair<AttributeSpec, std::shared_ptr<BasePropertyArray>>> out;
  std::vector<std::string> used;
  for (const auto& s : layout) {
    auto a = c.find(s.name);
    if (!a || property_components(*a) != s.components) continue;
    out.emplace_back(s, a);
    used.push_back(s.name);
  }
  if (include_new) {
    for (const auto& n : user) {
      if (std::find(used.begin(), used.end(), n) != used.end()) continue;
      auto a = c.find(n);
      if (!a || property_components(*a) == 0) continue;
      out.emplace_back(default_spec(*a), a);
    }
  }
  return out;
}

}  // namespace

// ------------------------------------------------------------------ MeshBuilder

struct MeshBuilder::Impl {
  StreamHeader header;
  std::vector<std::shared_ptr<BasePropertyArray>> vprops;
  std::vector<uint64_t> offsets{0};
  std::vector<uint64_t> indices;
  std::vector<std::vector<double>> fattr;  // per face attribute, components*faces
  std::vector<std::vector<double>> cattr;  // per corner attribute, components*corners
  uint64_t n_faces = 0;
};

MeshBuilder::MeshBuilder(HalfedgeMesh& mesh) : impl_(std::make_unique<Impl>()), mesh_(mesh) {}
MeshBuilder::~MeshBuilder() = default;

void MeshBuilder::begin(const StreamHeader& header) {
  if (mesh_.vertices_size() != 0)
    throw InvalidArgument("MeshBuilder: the mesh to build must be empty");
  impl_->header = header;
  mesh_.set_precision(header.precision);
  mesh_.metadata() = header.metadata;
  auto& md = impl_->header.metadata;
  for (const auto& s : md.vertex_attributes)
    impl_->vprops.push_back(add_attribute_property(mesh_.vertex_property_container(), s));
  impl_->fattr.resize(md.face_attributes.size());
  impl_->cattr.resize(md.corner_attributes.size());
  if (header.vertex_count) mesh_.reserve(*header.vertex_count, 0, 0);
  if (header.face_count) {
    reserve_huge(impl_->offsets, *header.face_count + 1);  // (huge pages: see reserve_huge)
    reserve_huge(impl_->indices, *header.face_count * 3);
  }
}

void MeshBuilder::vertices(const VertexBatch& b) {
  if (b.first != mesh_.vertices_size())
    throw InvalidArgument("MeshBuilder: vertex batches out of order");
  const auto& specs = impl_->header.metadata.vertex_attributes;
  for (size_t i = 0; i < b.count; ++i) {
    const double* p = b.positions + 3 * i;
    Vertex v = mesh_.add_vertex(Vec3(p[0], p[1], p[2]));
    for (size_t a = 0; a < impl_->vprops.size(); ++a)
      store_value(*impl_->vprops[a], v.idx(), b.attributes[a] + specs[a].components * i);
  }
}

void MeshBuilder::faces(const FaceBatch& b) {
  auto& I = *impl_;
  const uint64_t base = I.indices.size();
  const uint64_t corners = b.offsets[b.count];
  I.indices.insert(I.indices.end(), b.indices, b.indices + corners);
  for (size_t f = 1; f <= b.count; ++f) I.offsets.push_back(base + b.offsets[f]);
  const auto& md = I.header.metadata;
  for (size_t a = 0; a < I.fattr.size(); ++a)
    I.fattr[a].insert(I.fattr[a].end(), b.attributes[a],
                      b.attributes[a] + md.face_attributes[a].components * b.count);
  for (size_t a = 0; a < I.cattr.size(); ++a)
    I.cattr[a].insert(I.cattr[a].end(), b.corner_attributes[a],
                      b.corner_attributes[a] + md.corner_attributes[a].components * corners);
  I.n_faces += b.count;
}

void MeshBuilder::end(const ReadStats& stats) {
  auto& I = *impl_;
  read_stats_ = stats;
  std::vector<uint64_t> source;
  report_ = mesh_.build_from_polygons(I.offsets.data(), I.indices.data(), I.n_faces, &source,
                                      keep_fans_.empty() ? nullptr : &keep_fans_);
  const auto& md = I.header.metadata;
  for (size_t a = 0; a < I.fattr.size(); ++a) {
    auto p = add_attribute_property(mesh_.face_property_container(), md.face_attributes[a]);
    const int k = md.face_attributes[a].components;
    for (size_t f = 0; f < source.size(); ++f) store_value(*p, f, &I.fattr[a][k * source[f]]);
  }
  for (size_t a = 0; a < I.cattr.size(); ++a) {
    auto p = add_attribute_property(mesh_.halfedge_property_container(), md.corner_attributes[a]);
    const int k = md.corner_attributes[a].components;
    for (size_t f = 0; f < source.size(); ++f) {
      uint64_t c = I.offsets[source[f]];
      Halfedge h = mesh_.halfedge(mesh_.face_handle(static_cast<uint32_t>(f)));
      const Halfedge h0 = h;
      do {
        store_value(*p, h.idx(), &I.cattr[a][k * c++]);
        h = mesh_.next_halfedge(h);
      } while (h != h0);
    }
  }
  I = Impl();
}

// ------------------------------------------------------------------ emit_mesh

EmitLayout emit_layout(const HalfedgeMesh& mesh, const EmitOptions& opt) {
  const auto& md = mesh.metadata();
  EmitLayout l;
  for (auto& a : emitted(md.vertex_attributes, mesh.vertex_property_container(),
                         mesh.vertex_properties(), opt.include_new_properties))
    l.vertex.push_back(a.first);
  for (auto& a : emitted(md.face_attributes, mesh.face_property_container(), mesh.face_properties(),
                         opt.include_new_properties))
    l.face.push_back(a.first);
  if (opt.include_corner_attributes)
    for (auto& a : emitted(md.corner_attributes, mesh.halfedge_property_container(),
                           mesh.halfedge_properties(), opt.include_new_properties))
      l.corner.push_back(a.first);
  return l;
}

void load_attribute(const PropertyContainer& c, const AttributeSpec& spec, const uint32_t* ids,
                    size_t n, double* out) {
  auto a = c.find(spec.name);
  const int k = spec.components;
  if (!a || property_components(*a) != k) {
    std::fill(out, out + k * n, std::numeric_limits<double>::quiet_NaN());
    return;
  }
  for (size_t i = 0; i < n; ++i) load_value(*a, ids[i], out + k * i, spec.file_type);
}

void emit_mesh(const HalfedgeMesh& mesh, MeshSink& sink, const EmitOptions& opt) {
  const bool garbage = mesh.has_garbage();
  std::vector<uint64_t> vmap;
  if (garbage) {
    vmap.assign(mesh.vertices_size(), ~uint64_t(0));
    uint64_t k = 0;
    for (Vertex v : mesh.vertices()) vmap[v.idx()] = k++;
  }
  const auto& md = mesh.metadata();
  auto vattr = emitted(md.vertex_attributes, mesh.vertex_property_container(),
                       mesh.vertex_properties(), opt.include_new_properties);
  auto fattr = emitted(md.face_attributes, mesh.face_property_container(), mesh.face_properties(),
                       opt.include_new_properties);
  decltype(vattr) cattr;
  if (opt.include_corner_attributes)
    cattr = emitted(md.corner_attributes, mesh.halfedge_property_container(),
                    mesh.halfedge_properties(), opt.include_new_properties);

  StreamHeader h;
  h.source = opt.source;
  h.vertex_count = mesh.n_vertices();
  h.face_count = mesh.n_faces();
  h.precision = mesh.precision();
  h.metadata = md;
  h.metadata.vertex_attributes.clear();
  h.metadata.face_attributes.clear();
  h.metadata.corner_attributes.clear();
  for (auto& a : vattr) h.metadata.vertex_attributes.push_back(a.first);
  for (auto& a : fattr) h.metadata.face_attributes.push_back(a.first);
  for (auto& a : cattr) h.metadata.corner_attributes.push_back(a.first);
  sink.begin(h);

  const size_t B = std::max<size_t>(1, opt.batch_size);
  ReadStats stats;
  {
    std::vector<double> pos;
    std::vector<std::vector<double>> attr(vattr.size());
    std::vector<uint32_t> ids;
    VertexBatch vb;
    auto flush = [&]() {
      if (ids.empty()) return;
      vb.count = ids.size();
      vb.positions = pos.data();
      vb.attributes.clear();
      for (size_t a = 0; a < vattr.size(); ++a) {
        const int k = vattr[a].first.components;
        attr[a].resize(k * ids.size());
        for (size_t i = 0; i < ids.size(); ++i)
          load_value(*vattr[a].second, ids[i], &attr[a][k * i], vattr[a].first.file_type);
        vb.attributes.push_back(attr[a].data());
      }
      sink.vertices(vb);
      stats.vertices += vb.count;
      vb.first += vb.count;
      ids.clear();
      pos.clear();
    };
    for (Vertex v : mesh.vertices()) {
      const Vec3& p = mesh.position(v);
      pos.insert(pos.end(), {p[0], p[1], p[2]});
      ids.push_back(v.idx());
      if (ids.size() == B) flush();
    }
    flush();
  }
  {
    std::vector<uint64_t> offsets{0}, indices;
    std::vector<uint32_t> fids, hids;
    std::vector<std::vector<double>> fa(fattr.size()), ca(cattr.size());
    FaceBatch fb;
    auto flush = [&]() {
      if (fids.empty()) return;
      fb.count = fids.size();
      fb.offsets = offsets.data();
      fb.indices = indices.data();
      fb.attributes.clear();
      fb.corner_attributes.clear();
      for (size_t a = 0; a < fattr.size(); ++a) {
        const int k = fattr[a].first.components;
        fa[a].resize(k * fids.size());
        for (size_t i = 0; i < fids.size(); ++i)
          load_value(*fattr[a].second, fids[i], &fa[a][k * i], fattr[a].first.file_type);
        fb.attributes.push_back(fa[a].data());
      }
      for (size_t a = 0; a < cattr.size(); ++a) {
        const int k = cattr[a].first.components;
        ca[a].resize(k * hids.size());
        for (size_t i = 0; i < hids.size(); ++i)
          load_value(*cattr[a].second, hids[i], &ca[a][k * i], cattr[a].first.file_type);
        fb.corner_attributes.push_back(ca[a].data());
      }
      sink.faces(fb);
      stats.faces += fb.count;
      fb.first += fb.count;
      fids.clear();
      hids.clear();
      offsets.assign(1, 0);
      indices.clear();
    };
    for (Face f : mesh.faces()) {
      for (Halfedge he : mesh.halfedges(f)) {
        const uint32_t v = mesh.to_vertex(he).idx();
        indices.push_back(garbage ? vmap[v] : v);
        hids.push_back(he.idx());
      }
      offsets.push_back(indices.size());
      fids.push_back(f.idx());
      if (fids.size() == B) flush();
    }
    flush();
  }
  sink.end(stats);
}

}  // namespace meshpipe
