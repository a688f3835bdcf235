// Properties of a ChunkedMesh: the paper's add_/get_/has_/remove_<kind>_<type>_property family
// over every chunk of a store, element access by handle (seam copies kept equal), and numpy
// arrays per chunk (a read-only view without a copy) or, for meshes that fit, as one array
// over the canonical elements in iteration order.
#include <algorithm>
#include <atomic>
#include <cstring>
#include <limits>
#include <mutex>

#include "bind_chunked.h"
#include "bind_guard.h"
#include "bind_properties.h"
#include "core/selection.h"

namespace meshpipe::python {

namespace {

struct ChunkedProperty {
  std::shared_ptr<ChunkedMesh> mesh;
  ElementKind kind = ElementKind::Vertex;
  PropertyType type = PropertyType::Float;
  std::string name;
};

const char* kind_word(ElementKind k) {
  static const char* n[] = {"vertex", "halfedge", "edge", "face"};
  return n[int(k)];
}

/// Calls fn(T{}) with the C++ value type of `t`.
template <class Fn>
void with_type(PropertyType t, Fn&& fn) {
  if (!visit_property_type(t, fn)) throw py::type_error("unsupported property type");
}

/// Calls fn(H{}) with the handle type of `k`.
template <class Fn>
void with_kind(ElementKind k, Fn&& fn) {
  switch (k) {
    case ElementKind::Vertex:
      return fn(Vertex{});
    case ElementKind::Halfedge:
      return fn(Halfedge{});
    case ElementKind::Edge:
      return fn(Edge{});
    default:
      return fn(Face{});
  }
}

/// The values array of property p in one chunk mesh (throws if it is missing there).
template <class H, class T>
HugeVector<T>& values(const HalfedgeMesh& m, const ChunkedProperty& p) {
  auto prop = KindProps<H>::template get<T>(m, p.name);
  if (!prop)
    throw py::key_error("chunk " + std::to_string(m.chunk_id()) + " has no " + kind_word(p.kind) +
                        " property '" + p.name + "' (removed?)");
  return prop.vector();
}

template <class T>
constexpr int width() {
  return TypeName<T>::components;
}
template <class T>
auto np_dtype() {
  if constexpr (std::is_same_v<T, int32_t>)
    return py::dtype::of<int32_t>();
  else if constexpr (std::is_same_v<T, float>)
    return py::dtype::of<float>();
  else
    return py::dtype::of<double>();
}
template <class T, class A>
const void* raw(const std::vector<T, A>& v) {
  if constexpr (width<T>() == 1)
    return v.data();
  else
    return v.empty() ? nullptr : v.data()->data();
}
template <class T, class A>
void* raw(std::vector<T, A>& v) {
  if constexpr (width<T>() == 1)
    return v.data();
  else
    return v.empty() ? nullptr : v.data()->data();
}

/// The other copies of element (chunk, local) of kind k: every member of its group but itself.
std::vector<SeamIndex::Member> other_copies(const SeamIndex& ix, ElementKind k, uint32_t c,
                                            uint32_t l) {
  std::vector<SeamIndex::Member> out;
  auto find = [](const std::vector<std::pair<uint32_t, uint32_t>>& v, uint32_t x) -> int64_t {
    auto it = std::lower_bound(v.begin(), v.end(), std::make_pair(x, 0u));
    return (it != v.end() && it->first == x) ? int64_t(it->second) : -1;
  };
  if (k == ElementKind::Vertex) {
    const int64_t g = find(ix.vertex_group_of[c], l);
    if (g >= 0)
      for (uint64_t i = ix.vertex_offsets[g]; i < ix.vertex_offsets[g + 1]; ++i)
        if (ix.vertex_members[i].chunk != c || ix.vertex_members[i].local != l)
          out.push_back(ix.vertex_members[i]);
  } else if (k == ElementKind::Edge) {
    const int64_t q = find(ix.edge_pair_of[c], l);
    if (q >= 0) {
      const auto& pr = ix.edge_pairs[q];
      out.push_back(pr.first.chunk == c && pr.first.local == l ? pr.second : pr.first);
    }
  }
  return out;
}

/// The canonical copy of (chunk, local) of kind k (itself if it is canonical).
SeamIndex::Member canonical_copy(const SeamIndex& ix, ElementKind k, uint32_t c, uint32_t l) {
  if (ix.is_canonical(k, c, l)) return {c, l};
  for (const auto& m : other_copies(ix, k, c, l))
    if (ix.is_canonical(k, m.chunk, m.local)) return m;
  return {c, l};  // a border halfedge: it has no canonical copy of its own
}

void check_handle(const ChunkedProperty& p, const SeamIndex& ix, Handle h) {
  if (!h.is_valid() || h.chunk() >= ix.n_chunks() || h.idx() >= ix.layout(p.kind)[h.chunk()])
    throw py::index_error(std::string(element_kind_name(p.kind)) + "(" + std::to_string(h.chunk()) +
                          ":" + std::to_string(h.idx()) + ") is not an element of this mesh");
}

Handle handle_arg(const ChunkedProperty& p, py::handle h) {
  Handle out;
  with_kind(p.kind, [&](auto H0) {
    using H = decltype(H0);
    if (!py::isinstance<H>(h))
      throw py::type_error(std::string("a ") + element_kind_name(p.kind) +
                           " property is indexed by " + element_kind_name(p.kind) + " handles");
    out = h.cast<H>();
  });
  return out;
}

py::object get_item(const ChunkedProperty& p, py::handle hh) {
  const Handle h = handle_arg(p, hh);
  auto ix = p.mesh->seam_index();
  check_handle(p, *ix, h);
  py::object out;
  auto pin = p.mesh->pin(h.chunk());
  with_kind(p.kind, [&](auto H0) {
    with_type(p.type, [&](auto T0) {
      using H = decltype(H0);
      using T = decltype(T0);
      out = py::cast(values<H, T>(pin->mesh, p)[h.idx()]);
    });
  });
  return out;
}

void set_item(const ChunkedProperty& p, py::handle hh, py::handle value) {
  const Handle h = handle_arg(p, hh);
  auto ix = p.mesh->seam_index();
  check_handle(p, *ix, h);
  std::vector<SeamIndex::Member> targets = other_copies(*ix, p.kind, h.chunk(), h.idx());
  targets.push_back({h.chunk(), h.idx()});
  with_kind(p.kind, [&](auto H0) {
    with_type(p.type, [&](auto T0) {
      using H = decltype(H0);
      using T = decltype(T0);
      const T v = value.cast<T>();
      for (const auto& t : targets) {
        auto pin = p.mesh->pin(t.chunk);
        values<H, T>(pin.mutable_chunk().mesh, p)[t.local] = v;
      }
    });
  });
}

/// Read-only view of one chunk's values (no copy; it keeps the values alive).
py::array chunk_array(const ChunkedProperty& p, uint32_t c) {
  if (c >= p.mesh->n_chunks()) throw py::index_error("no chunk " + std::to_string(c));
  py::array out;
  auto pin = p.mesh->pin(c);
  with_kind(p.kind, [&](auto H0) {
    with_type(p.type, [&](auto T0) {
      using H = decltype(H0);
      using T = decltype(T0);
      auto prop = KindProps<H>::template get<T>(pin->mesh, p.name);
      if (!prop) throw py::key_error("chunk " + std::to_string(c) + " has no property " + p.name);
      auto keep = new std::shared_ptr<PropertyArray<T>>(prop.array());
      py::capsule base(keep,
                       [](void* x) { delete static_cast<std::shared_ptr<PropertyArray<T>>*>(x); });
      const auto& v = prop.vector();
      std::vector<py::ssize_t> shape{static_cast<py::ssize_t>(v.size())};
      std::vector<py::ssize_t> strides{static_cast<py::ssize_t>(sizeof(T))};
      if (width<T>() > 1) {
        shape.push_back(width<T>());
        strides.push_back(sizeof(double));
      }
      out = py::array(np_dtype<T>(), shape, strides, raw(v), base);
      py::detail::array_proxy(out.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
    });
  });
  return out;
}

/// Write one chunk's values (all rows, storage order), then make seam copies agree: rows of
/// non-canonical copies take their canonical copy's value, canonical rows are pushed to
/// their copies in other chunks.
void set_chunk_array(const ChunkedProperty& p, uint32_t c, py::object values_in) {
  if (c >= p.mesh->n_chunks()) throw py::index_error("no chunk " + std::to_string(c));
  auto ix = p.mesh->seam_index();
  with_kind(p.kind, [&](auto H0) {
    with_type(p.type, [&](auto T0) {
      using H = decltype(H0);
      using T = decltype(T0);
      using S = std::conditional_t<width<T>() == 1, T, double>;
      auto a = py::array_t<S, py::array::c_style | py::array::forcecast>::ensure(values_in);
      const size_t n = ix->layout(p.kind)[c];
      const bool ok = a && (width<T>() == 1 ? a.ndim() == 1 && size_t(a.shape(0)) == n
                                            : a.ndim() == 2 && size_t(a.shape(0)) == n &&
                                                  a.shape(1) == width<T>());
      if (!ok)
        throw py::value_error("set_array: chunk " + std::to_string(c) + " needs an array of " +
                              std::to_string(n) + " rows" +
                              (width<T>() > 1 ? " x " + std::to_string(width<T>()) : ""));
      {
        auto pin = p.mesh->pin(c);
        auto& v = values<H, T>(pin.mutable_chunk().mesh, p);
        std::memcpy(raw(v), a.data(), n * sizeof(T));
      }
      for (uint32_t l = 0; l < n; ++l) {
        const auto copies = other_copies(*ix, p.kind, c, l);
        if (copies.empty()) continue;
        const SeamIndex::Member canon = canonical_copy(*ix, p.kind, c, l);
        T value;
        {
          auto pin = p.mesh->pin(canon.chunk);
          value = values<H, T>(pin->mesh, p)[canon.local];
        }
        std::vector<SeamIndex::Member> all = copies;
        all.push_back({c, l});
        for (const auto& t : all) {
          if (t.chunk == canon.chunk && t.local == canon.local) continue;
          auto pin = p.mesh->pin(t.chunk);
          values<H, T>(pin.mutable_chunk().mesh, p)[t.local] = value;
        }
      }
    });
  });
}

/// Canonical elements of chunk c (sorted local indices), and all chunks' counts.
std::vector<uint32_t> canonical_of(const SeamIndex& ix, ElementKind k, uint32_t c) {
  const auto& skip = ix.non_canonical(k, c);
  std::vector<uint32_t> out;
  const uint32_t n = static_cast<uint32_t>(ix.layout(k)[c]);
  out.reserve(n - skip.size());
  size_t s = 0;
  for (uint32_t i = 0; i < n; ++i) {
    while (s < skip.size() && skip[s] < i) ++s;
    if (s < skip.size() && skip[s] == i) continue;
    out.push_back(i);
  }
  return out;
}

/// One array over every canonical element, chunk by chunk (vertices() order for vertices).
py::array to_numpy(const ChunkedProperty& p) {
  auto ix = p.mesh->seam_index();
  py::array out;
  with_kind(p.kind, [&](auto H0) {
    with_type(p.type, [&](auto T0) {
      using H = decltype(H0);
      using T = decltype(T0);
      uint64_t total = 0;
      std::vector<std::vector<uint32_t>> canon(ix->n_chunks());
      for (uint32_t c = 0; c < ix->n_chunks(); ++c) {
        canon[c] = canonical_of(*ix, p.kind, c);
        total += canon[c].size();
      }
      const uint64_t budget = p.mesh->is_store() ? p.mesh->memory_budget().work_available()
                                                 : std::numeric_limits<uint64_t>::max();
      if (total * sizeof(T) > budget)
        throw BudgetError("to_numpy: " + std::to_string((total * sizeof(T)) >> 20) +
                          " MiB do not fit the memory budget of " + std::to_string(budget >> 20) +
                          " MiB: read it chunk by chunk with array(chunk)");
      std::vector<py::ssize_t> shape{static_cast<py::ssize_t>(total)};
      if (width<T>() > 1) shape.push_back(width<T>());
      out = py::array(np_dtype<T>(), shape);
      char* dst = static_cast<char*>(out.mutable_data());
      for (uint32_t c = 0; c < ix->n_chunks(); ++c) {
        auto pin = p.mesh->pin(c);
        const auto& v = values<H, T>(pin->mesh, p);
        for (uint32_t i : canon[c]) {
          std::memcpy(dst, &v[i], sizeof(T));
          dst += sizeof(T);
        }
      }
    });
  });
  return out;
}

/// The inverse of to_numpy(): one row per canonical element; copies get their canonical
/// copy's row.
void from_numpy(const ChunkedProperty& p, py::object in) {
  auto ix = p.mesh->seam_index();
  with_kind(p.kind, [&](auto H0) {
    with_type(p.type, [&](auto T0) {
      using H = decltype(H0);
      using T = decltype(T0);
      using S = std::conditional_t<width<T>() == 1, T, double>;
      std::vector<std::vector<uint32_t>> canon(ix->n_chunks());
      std::vector<uint64_t> offset(ix->n_chunks() + 1, 0);
      for (uint32_t c = 0; c < ix->n_chunks(); ++c) {
        canon[c] = canonical_of(*ix, p.kind, c);
        offset[c + 1] = offset[c] + canon[c].size();
      }
      auto a = py::array_t<S, py::array::c_style | py::array::forcecast>::ensure(in);
      const uint64_t total = offset.back();
      const bool ok = a && size_t(a.shape(0)) == total &&
                      (width<T>() == 1 ? a.ndim() == 1 : a.ndim() == 2 && a.shape(1) == width<T>());
      if (!ok)
        throw py::value_error("from_numpy: " + std::to_string(total) + " rows expected (one per " +
                              kind_word(p.kind) + ", as to_numpy() gives them)");
      const T* src = reinterpret_cast<const T*>(a.data());
      auto rank = [&](uint32_t c, uint32_t l) {
        return offset[c] +
               (std::lower_bound(canon[c].begin(), canon[c].end(), l) - canon[c].begin());
      };
      for (uint32_t c = 0; c < ix->n_chunks(); ++c) {
        auto pin = p.mesh->pin(c);
        auto& v = values<H, T>(pin.mutable_chunk().mesh, p);
        for (size_t r = 0; r < canon[c].size(); ++r) v[canon[c][r]] = src[offset[c] + r];
        for (uint32_t l : ix->non_canonical(p.kind, c)) {
          const SeamIndex::Member m = canonical_copy(*ix, p.kind, c, l);
          if (m.chunk != c || m.local != l) v[l] = src[rank(m.chunk, m.local)];
        }
      }
    });
  });
}

/// The store's manifest lists the user properties of the chunks (chunk 0 stands for all).
void update_schemas(const PyChunked& m) {
  if (m.mesh->n_chunks() == 0) return;
  std::vector<PropertySchema> out;
  auto pin = m.mesh->pin(0);
  auto add = [&](ElementKind k, const PropertyContainer& pc,
                 const std::vector<std::string>& names) {
    for (auto& n : names) out.push_back({k, n, pc.find(n)->type()});
  };
  const HalfedgeMesh& hm = pin->mesh;
  add(ElementKind::Vertex, hm.vertex_property_container(), hm.vertex_properties());
  add(ElementKind::Halfedge, hm.halfedge_property_container(), hm.halfedge_properties());
  add(ElementKind::Edge, hm.edge_property_container(), hm.edge_properties());
  add(ElementKind::Face, hm.face_property_container(), hm.face_properties());
  pin = ChunkedMesh::Pin();
  m.mesh->set_property_schemas(std::move(out));
}

template <class H, class T>
void bind_family(py::class_<PyChunked>& c) {
  const std::string k = KindName<H>::lower, t = TypeName<T>::lower;
  const ElementKind kind = element_kind_of<H>();
  const PropertyType type = property_type_of<T>();
  auto make = [kind, type](const PyChunked& m, const std::string& name) {
    ChunkedProperty p;
    p.mesh = m.mesh;
    p.kind = kind;
    p.type = type;
    p.name = name;
    return p;
  };
  auto add = [make](PyChunked& m, const std::string& name, py::object def, bool or_get) {
    if (name.empty() || is_internal_name(name))
      throw py::value_error("property name '" + name + "' is empty or reserved (mp:...)");
    const T d = def.is_none() ? zero_value<T>() : def.cast<T>();
    std::mutex mu;
    bool clash = false;
    {
      MeshUse use(m.mesh.get(), "add_property", Use::Write);
      py::gil_scoped_release r;
      m.mesh->for_each_chunk_mut([&](Chunk& ch) {
        if (KindProps<H>::template get<T>(ch.mesh, name)) {
          if (!or_get) {
            std::lock_guard<std::mutex> l(mu);
            clash = true;
          }
          return;
        }
        if (KindProps<H>::container(ch.mesh).find(name)) {
          std::lock_guard<std::mutex> l(mu);
          clash = true;
          return;
        }
        KindProps<H>::template add<T>(ch.mesh, name, d);
      });
    }
    if (clash)
      throw py::value_error(std::string(KindName<H>::lower) + " property '" + name +
                            "' exists already" + (or_get ? " with another type" : ""));
    update_schemas(m);
    return make(m, name);
  };
  c.def(("add_" + k + "_" + t + "_property").c_str(),
        [add](PyChunked& m, const std::string& name, py::object def) {
          return add(m, name, def, false);
        },
        py::arg("name"), py::arg("default_value") = py::none(),
        ("Add a " + t + " property to every " + k +
         " of every chunk (ValueError if it exists). The chunks change: commit() keeps it.")
            .c_str());
  c.def((k + "_" + t + "_property").c_str(),
        [add](PyChunked& m, const std::string& name, py::object def) {
          return add(m, name, def, true);
        },
        py::arg("name"), py::arg("def_val") = py::none(),
        "Get the property, adding it if missing.");
  c.def(("get_" + k + "_" + t + "_property").c_str(),
        [make](const PyChunked& m, const std::string& name) -> py::object {
          if (m.mesh->n_chunks() == 0) return py::none();
          auto pin = m.mesh->pin(0);
          if (!KindProps<H>::template get<T>(pin->mesh, name)) return py::none();
          return py::cast(make(m, name));
        },
        py::arg("name"), "The property, or None.");
  c.def(("has_" + k + "_" + t + "_property").c_str(),
        [](const PyChunked& m, const std::string& name) {
          if (m.mesh->n_chunks() == 0) return false;
          auto pin = m.mesh->pin(0);
          return bool(KindProps<H>::template get<T>(pin->mesh, name));
        },
        py::arg("name"), "True if the property exists with this type.");
  c.def(("remove_" + k + "_" + t + "_property").c_str(),
        [](PyChunked& m, py::object prop) {
          const std::string name = py::isinstance<py::str>(prop)
                                       ? prop.cast<std::string>()
                                       : prop.cast<ChunkedProperty&>().name;
          std::atomic<bool> any{false};
          {
            MeshUse use(m.mesh.get(), "remove_property", Use::Write);
            py::gil_scoped_release r;
            m.mesh->for_each_chunk_mut([&](Chunk& ch) {
              auto p = KindProps<H>::template get<T>(ch.mesh, name);
              if (p && KindProps<H>::remove(ch.mesh, name)) any = true;
            });
          }
          if (any) update_schemas(m);
          return bool(any);
        },
        py::arg("property"), "Remove the property (given by object or name) from every chunk.");
}

template <class H>
void bind_kind_families(py::class_<PyChunked>& c) {
  for_each_property_type([&](auto v) { bind_family<H, decltype(v)>(c); });
}

std::vector<std::string> property_names(const PyChunked& m, const std::string& kind) {
  std::vector<std::string> out;
  if (m.mesh->n_chunks() == 0) return out;
  auto pin = m.mesh->pin(0);
  if (kind == "vertex") return KindProps<Vertex>::names(pin->mesh);
  if (kind == "halfedge") return KindProps<Halfedge>::names(pin->mesh);
  if (kind == "edge") return KindProps<Edge>::names(pin->mesh);
  if (kind == "face") return KindProps<Face>::names(pin->mesh);
  throw py::value_error("kind must be vertex, halfedge, edge or face");
}

}  // namespace

void bind_chunked_properties(py::module_& m, py::class_<PyChunked>& mesh) {
  py::class_<ChunkedProperty> p(
      m, "ChunkedProperty",
      "A property of a ChunkedMesh: one array per chunk, paged with the chunk. prop[h] reads\n"
      "and writes one element (a seam vertex's or border edge's copies are written together);\n"
      "array(chunk) is a read-only numpy view of a chunk's values (storage order) and\n"
      "set_array(chunk, values) writes them; to_numpy()/from_numpy() give one array over every\n"
      "element (each once, in vertices()/faces() order) when it fits the memory budget.");
  p.def_property_readonly(
      "name", [](const ChunkedProperty& x) { return x.name; }, "The property name.");
  p.def_property_readonly(
      "kind", [](const ChunkedProperty& x) { return kind_word(x.kind); }, "The element kind.");
  p.def_property_readonly(
      "type", [](const ChunkedProperty& x) { return property_type_name(x.type); },
      "The value type.");
  p.def("__getitem__", &get_item, py::arg("element"), "The value of one element.");
  p.def("__setitem__", &set_item, py::arg("element"), py::arg("value"),
        "Set one element's value (and its seam copies').");
  p.def("array", &chunk_array, py::arg("chunk"),
        "Read-only numpy view of chunk `chunk`'s values, no copy (rows = local indices).");
  p.def("set_array", &set_chunk_array, py::arg("chunk"), py::arg("values"),
        "Write chunk `chunk`'s values; seam copies are made to agree with their canonical copy.");
  p.def("to_numpy", &to_numpy,
        "Every element's value once, chunk by chunk (MemoryError beyond the memory budget).");
  p.def("from_numpy", &from_numpy, py::arg("values"), "Set every value from to_numpy()'s layout.");
  p.def("__repr__", [](const ChunkedProperty& x) {
    return std::string("ChunkedProperty(") + kind_word(x.kind) + " " + property_type_name(x.type) +
           " '" + x.name + "')";
  });
  bind_kind_families<Vertex>(mesh);
  bind_kind_families<Halfedge>(mesh);
  bind_kind_families<Edge>(mesh);
  bind_kind_families<Face>(mesh);
  mesh.def("property_names", &property_names, py::arg("kind"),
           "User property names of an element kind.");
  for (const char* kind : {"vertex", "halfedge", "edge", "face"})
    mesh.def(
        (std::string(kind) + "_properties").c_str(),
        [kind](const PyChunked& m) { return property_names(m, kind); },
        (std::string("Names of the ") + kind + " properties (as Mesh." + kind + "_properties()).")
            .c_str());
}

}  // namespace meshpipe::python
