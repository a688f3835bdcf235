// Selections over chunked meshes: every builder, conversion, topology operator, component
// labelling and deletion gives the same result on the in-memory bunny and on the same bunny
// imported as a store of many chunks paged under a budget that forces eviction.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>

#include "core/mesh_builder.h"
#include "ooc/chunked_mesh.h"
#include "ooc/import/importer.h"
#include "ooc/io/ply_io.h"
#include "ooc/store/store.h"
#include "ops/components.h"
#include "ops/delete_elements.h"
#include "ops/select.h"
#include "ops/select_convert.h"
#include "ops_test_util.h"

namespace fs = std::filesystem;
using namespace meshpipe;

namespace {

std::string tmp(const std::string& name) {
  return test::temp_path("sel", name);
}
std::string bunny() {
  return test::bunny_path();
}
std::string import_store(const std::string& in, const std::string& name, uint32_t chunk_faces) {
  return test::import_test_store(in, tmp(name), chunk_faces);
}

using Key = std::vector<uint64_t>;

/// Representation-independent identity of an element: global ids of its vertices (a face's
/// rotated to start at the smallest, keeping orientation; an edge's sorted).
Key key_of(const ChunkedMesh& m, ElementKind k, Handle h) {
  auto pin = m.pin(h.chunk());
  const HalfedgeMesh& hm = pin->mesh;
  auto g = [&](Vertex v) { return pin->global_ids[v.idx()]; };
  switch (k) {
    case ElementKind::Vertex:
      return {g(Vertex(h.chunk(), h.idx()))};
    case ElementKind::Halfedge: {
      Halfedge x(h.chunk(), h.idx());
      return {g(hm.from_vertex(x)), g(hm.to_vertex(x))};
    }
    case ElementKind::Edge: {
      Halfedge x = hm.halfedge(Edge(h.chunk(), h.idx()), 0);
      uint64_t a = g(hm.from_vertex(x)), b = g(hm.to_vertex(x));
      return {std::min(a, b), std::max(a, b)};
    }
    default: {
      Key f;
      for (Vertex v : hm.vertices(Face(h.chunk(), h.idx()))) f.push_back(g(v));
      std::rotate(f.begin(), std::min_element(f.begin(), f.end()), f.end());
      return f;
    }
  }
}

std::set<Key> keys(const ChunkedMesh& m, const Selection& s) {
  auto ix = m.seam_index();
  std::set<Key> out;
  for (Handle h : selected_handles(*ix, s)) out.insert(key_of(m, s.kind(), h));
  EXPECT_EQ(out.size(), count_selected(*ix, s)) << "a canonical element listed twice";
  return out;
}

/// Checks the seam invariants: copies agree, border halfedges clear.
void expect_copies_agree(const ChunkedMesh& m, const Selection& s) {
  auto ix = m.seam_index();
  const ChunkedBitset& b = s.bits();
  if (s.kind() == ElementKind::Vertex) {
    for (size_t g = 0; g < ix->n_vertex_groups(); ++g) {
      const auto& o = ix->vertex_members[ix->vertex_offsets[g]];
      for (uint64_t i = ix->vertex_offsets[g] + 1; i < ix->vertex_offsets[g + 1]; ++i) {
        const auto& x = ix->vertex_members[i];
        ASSERT_EQ(b.test(o.chunk, o.local), b.test(x.chunk, x.local));
      }
    }
  }
  if (s.kind() == ElementKind::Edge) {
    for (auto& [x, y] : ix->edge_pairs) {
      ASSERT_EQ(b.test(x.chunk, x.local), b.test(y.chunk, y.local));
    }
  }
  if (s.kind() == ElementKind::Halfedge) {
    for (uint32_t c = 0; c < ix->n_chunks(); ++c) {
      for (uint32_t h : ix->border_halfedges[c]) {
        ASSERT_FALSE(b.test(c, h));
      }
    }
  }
}

constexpr ElementKind kKinds[] = {ElementKind::Vertex, ElementKind::Halfedge, ElementKind::Edge,
                                  ElementKind::Face};

/// A pseudo-random selection decided by the element's key (so the same on both meshes).
Selection random_selection(const ChunkedMesh& m, ElementKind k, uint64_t seed) {
  return select_by_expr(m, k, [&](Handle h) {
    uint64_t x = seed;
    for (uint64_t g : key_of(m, k, h)) x = (x ^ g) * 0x9E3779B97F4A7C15ull;
    return ((x >> 29) % 3) == 0;
  });
}

struct BunnyPair : ::testing::Test {
  static void SetUpTestSuite() {
    if (!fs::exists(bunny())) return;
    store_path = new std::string(import_store(bunny(), "bunny.mps", 600));
  }
  static void TearDownTestSuite() {
    if (store_path) fs::remove_all(*store_path);
    delete store_path;
    store_path = nullptr;
  }
  void SetUp() override {
    if (!store_path) GTEST_SKIP() << "no " << bunny();
    mem = std::make_unique<ChunkedMesh>(ChunkedMesh::load(bunny()));
    // 1.5 MiB: far less than the decoded bunny in ~120 chunks, so every pass evicts.
    st = std::make_unique<ChunkedMesh>(ChunkedMesh::open(*store_path, 3 << 19));
    ASSERT_GT(st->n_chunks(), 50u);
  }
  void expect_same(const Selection& a, const Selection& b, const std::string& what) {
    expect_copies_agree(*mem, a);
    expect_copies_agree(*st, b);
    EXPECT_EQ(count_selected(*mem->seam_index(), a), count_selected(*st->seam_index(), b)) << what;
    EXPECT_TRUE(keys(*mem, a) == keys(*st, b)) << what;
  }
  static std::string* store_path;
  std::unique_ptr<ChunkedMesh> mem, st;
};
std::string* BunnyPair::store_path = nullptr;

}  // namespace

TEST_F(BunnyPair, BuildersAgree) {
  for (ElementKind k : kKinds) {
    const std::string n = element_kind_name(k);
    Selection a = select_all(*mem->seam_index(), k), b = select_all(*st->seam_index(), k);
    expect_same(a, b, "all " + n);
    const uint64_t expect_all = k == ElementKind::Vertex ? mem->n_vertices()
                                : k == ElementKind::Face ? mem->n_faces()
                                : k == ElementKind::Edge ? mem->n_edges()
                                                         : 2 * mem->n_edges();
    EXPECT_EQ(count_selected(*st->seam_index(), b), expect_all) << n;
    expect_same(select_boundary(*mem, k), select_boundary(*st, k), "boundary " + n);
    const Volume ball = Volume::make_sphere(Vec3(-0.03, 0.1, 0.0), 0.05);
    Selection ia = select_inside(*mem, k, ball), ib = select_inside(*st, k, ball);
    EXPECT_GT(count_selected(*mem->seam_index(), ia), 100u) << n;
    expect_same(ia, ib, "inside " + n);
    expect_same(random_selection(*mem, k, 7), random_selection(*st, k, 7), "expr " + n);
  }
  // boundary counts known for the bunny: 223 boundary edges in 5 loops
  EXPECT_EQ(count_selected(*st->seam_index(), select_boundary(*st, ElementKind::Edge)), 223u);
  EXPECT_EQ(count_selected(*st->seam_index(), select_boundary(*st, ElementKind::Halfedge)), 223u);
  EXPECT_EQ(count_selected(*st->seam_index(), select_boundary(*st, ElementKind::Vertex)),
            223u + (35947u - 34834u));  // loops have as many vertices as edges; + isolated
}

TEST_F(BunnyPair, ConversionsAgree) {
  for (ElementKind from : kKinds) {
    Selection a = random_selection(*mem, from, 3), b = random_selection(*st, from, 3);
    for (ElementKind to : kKinds)
      for (unsigned min : {1u, 2u}) {
        const std::string what = std::string(element_kind_name(from)) + " -> " +
                                 element_kind_name(to) + " min " + std::to_string(min);
        Selection ca = convert_selection(*mem, a, to, min);
        Selection cb = convert_selection(*st, b, to, min);
        expect_same(ca, cb, what);
      }
  }
}

TEST_F(BunnyPair, ConversionsMeanWhatTheySay) {
  // vertex -> face with min 3: exactly the faces whose three vertices are selected
  Selection v = random_selection(*st, ElementKind::Vertex, 11);
  Selection f = convert_selection(*st, v, ElementKind::Face, 3);
  auto vk = keys(*st, v);
  uint64_t expect = 0;
  st->for_each_face([&](Face x) {
    Key k = key_of(*st, ElementKind::Face, x);
    bool all = true;
    for (uint64_t g : k) all = all && vk.count({g});
    expect += all;
  });
  EXPECT_EQ(count_selected(*st->seam_index(), f), expect);
  EXPECT_GT(expect, 0u);
}

TEST_F(BunnyPair, GrowShrinkFloodAgree) {
  for (ElementKind k : kKinds) {
    const std::string n = element_kind_name(k);
    Selection a = select_inside(*mem, k, Volume::make_sphere(Vec3(0.0, 0.12, 0.0), 0.02));
    Selection b = select_inside(*st, k, Volume::make_sphere(Vec3(0.0, 0.12, 0.0), 0.02));
    const uint64_t before = count_selected(*st->seam_index(), b);
    grow_selection(*mem, a, 3);
    grow_selection(*st, b, 3);
    expect_same(a, b, "grow " + n);
    EXPECT_GT(count_selected(*st->seam_index(), b), before) << n;
    shrink_selection(*mem, a, 2);
    shrink_selection(*st, b, 2);
    expect_same(a, b, "shrink " + n);
    flood_selection(*mem, a);
    flood_selection(*st, b);
    expect_same(a, b, "flood " + n);
  }
  // A flood from one vertex reaches the whole (single) component of the bunny.
  Selection one = empty_selection(*st->seam_index(), ElementKind::Vertex);
  Vertex v0;
  st->for_each_vertex([&](Vertex v) {
    if (!v0.is_valid() && !st->pin(v.chunk())->mesh.is_isolated(v)) v0 = v;
  });
  one.select(v0);
  sync_copies(*st->seam_index(), one, CopyRule::Owner);
  flood_selection(*st, one);
  EXPECT_EQ(count_selected(*st->seam_index(), one), 34834u);
}

TEST_F(BunnyPair, BooleanIdentities) {
  for (ElementKind k : kKinds) {
    auto ix = st->seam_index();
    Selection a = random_selection(*st, k, 21), b = random_selection(*st, k, 22);
    // De Morgan: ~(a | b) == ~a & ~b
    Selection l = a;
    l.combine(b);
    invert_selection(*ix, l);
    Selection na = a, nb = b;
    invert_selection(*ix, na);
    invert_selection(*ix, nb);
    na.intersect(nb);
    EXPECT_TRUE(l == na) << element_kind_name(k);
    // invert twice
    Selection t = a;
    invert_selection(*ix, t);
    invert_selection(*ix, t);
    EXPECT_TRUE(t == a);
    // counts: |a| + |~a| == all
    Selection inv = a;
    invert_selection(*ix, inv);
    EXPECT_EQ(count_selected(*ix, a) + count_selected(*ix, inv),
              count_selected(*ix, select_all(*ix, k)));
    expect_copies_agree(*st, inv);
    // subtract: a - b == a & ~b
    Selection s = a;
    s.subtract(b);
    Selection s2 = a;
    Selection b2 = b;
    invert_selection(*ix, b2);
    s2.intersect(b2);
    EXPECT_TRUE(s == s2);
  }
}

TEST_F(BunnyPair, ComponentsAndDeletionAgree) {
  ComponentsResult ca = connected_components(*mem), cb = connected_components(*st);
  // one surface component plus every unreferenced vertex of the file on its own
  EXPECT_EQ(ca.n_components, 1u + (35947u - 34834u));
  EXPECT_EQ(ca.n_faces, cb.n_faces);
  EXPECT_EQ(ca.n_vertices, cb.n_vertices);
  EXPECT_EQ(ca.n_faces[0], 69451u);
  // Delete a ball of faces: same counts and same faces after, topology valid in every chunk.
  const Volume ball = Volume::make_sphere(Vec3(-0.03, 0.1, 0.0), 0.05);
  DeleteResult ra = delete_selected(*mem, select_inside(*mem, ElementKind::Face, ball));
  DeleteResult rb = delete_selected(*st, select_inside(*st, ElementKind::Face, ball));
  EXPECT_LT(ra.faces, ra.faces_before);
  EXPECT_EQ(ra.faces, rb.faces);
  EXPECT_EQ(ra.vertices, rb.vertices);
  EXPECT_EQ(ra.edges, rb.edges);
  EXPECT_EQ(ra.boundary_edges, rb.boundary_edges);
  EXPECT_EQ(st->n_faces(), rb.faces);
  EXPECT_EQ(mem->n_faces(), ra.faces);
  EXPECT_EQ(mem->n_boundary_edges(), ra.boundary_edges);
  expect_same(select_all(*mem->seam_index(), ElementKind::Face),
              select_all(*st->seam_index(), ElementKind::Face), "faces after delete");
  expect_same(select_boundary(*mem, ElementKind::Halfedge),
              select_boundary(*st, ElementKind::Halfedge), "boundary after delete");
  st->for_each_chunk([](const Chunk& c) {
    auto t = c.mesh.check_topology();
    ASSERT_TRUE(t.ok()) << "chunk " << c.id;
  });
  // Small components (the isolated vertices) go; the surface stays.
  Selection small = select_small_components(*st, 10);
  EXPECT_EQ(count_selected(*st->seam_index(), small), 35947u - 34834u);
  delete_selected(*st, small);
  EXPECT_EQ(connected_components(*st).n_components, 1u);
  EXPECT_EQ(st->n_faces(), rb.faces);
  // Commit, reopen, verify: the store is consistent and has the new counts.
  st->commit();
  auto report = verify_store(*store_path);
  EXPECT_TRUE(report.ok()) << (report.problems.empty() ? "" : report.problems[0]);
  ChunkedMesh again = ChunkedMesh::open(*store_path, 3 << 19);
  EXPECT_EQ(again.n_faces(), rb.faces);
  EXPECT_EQ(again.n_vertices(), 34834u - (ra.vertices_before - ra.vertices) + 0u);
}

TEST(SelectionOps, StaleSelectionIsRejected) {
  HalfedgeMesh m;
  Vertex a = m.add_vertex(Vec3(0, 0, 0)), b = m.add_vertex(Vec3(1, 0, 0)),
         c = m.add_vertex(Vec3(0, 1, 0)), d = m.add_vertex(Vec3(1, 1, 0));
  m.add_triangle(a, b, c);
  m.add_triangle(b, d, c);
  ChunkedMesh cm = ChunkedMesh::from_mesh(m);
  Selection f = select_all(*cm.seam_index(), ElementKind::Face);
  f.deselect(Face(0, 1));
  Selection stale = select_all(*cm.seam_index(), ElementKind::Vertex);
  DeleteResult r = delete_selected(cm, f);
  EXPECT_EQ(r.faces, 1u);
  EXPECT_EQ(r.vertices, 3u);  // a is left without faces and goes with its face
  EXPECT_THROW(count_selected(*cm.seam_index(), stale), InvalidArgument);
  EXPECT_THROW(convert_selection(cm, stale, ElementKind::Face), InvalidArgument);
}

TEST(SelectionOps, ComponentsOfSeparatePiecesAcrossChunks) {
  // k separate grid patches in a row, imported with small chunks so pieces span chunks.
  const int k = 7, n = 30;
  std::string ply = tmp("pieces.ply");
  {
    HalfedgeMesh m;
    for (int p = 0; p < k; ++p) {
      std::vector<Vertex> v;
      for (int j = 0; j <= n; ++j)
        for (int i = 0; i <= n; ++i)
          v.push_back(m.add_vertex(Vec3(p * 2.0 + i / double(n), j / double(n), 0)));
      for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) {
          Vertex a = v[j * (n + 1) + i], b = v[j * (n + 1) + i + 1], c = v[(j + 1) * (n + 1) + i],
                 d = v[(j + 1) * (n + 1) + i + 1];
          m.add_triangle(a, b, d);
          m.add_triangle(a, d, c);
        }
    }
    PlyWriter w(ply);
    emit_mesh(m, w);
  }
  std::string store = import_store(ply, "pieces.mps", 200);
  ChunkedMesh st = ChunkedMesh::open(store, 1 << 20);
  ASSERT_GT(st.n_chunks(), size_t(2 * k));
  ComponentsOptions o;
  o.face_property = "component";
  ComponentsResult r = connected_components(st, o);
  ASSERT_EQ(r.n_components, uint64_t(k));
  for (int p = 0; p < k; ++p) {
    EXPECT_EQ(r.n_faces[p], uint64_t(2 * n * n));
    EXPECT_EQ(r.n_vertices[p], uint64_t((n + 1) * (n + 1)));
  }
  // the label property: every face of piece p (x in [2p, 2p+1]) carries label p
  st.for_each_chunk([&](const Chunk& c) {
    auto lab = c.mesh.get_face_property<int>("component");
    ASSERT_TRUE(lab);
    for (Face f : c.mesh.faces()) {
      const double x = c.mesh.position(c.mesh.to_vertex(c.mesh.halfedge(f))).x();
      ASSERT_EQ(lab[f], int(x / 2.0 + 1e-9)) << "chunk " << c.id;
    }
  });
  fs::remove_all(store);
  fs::remove(ply);
}

TEST(SelectionOps, SavedSelectionsAreVerifiedAndSurviveGarbageCollection) {
  HalfedgeMesh m;
  std::vector<Vertex> v;
  for (int j = 0; j <= 20; ++j)
    for (int i = 0; i <= 20; ++i) v.push_back(m.add_vertex(Vec3(i, j, 0)));
  for (int j = 0; j < 20; ++j)
    for (int i = 0; i < 20; ++i) {
      m.add_triangle(v[j * 21 + i], v[j * 21 + i + 1], v[(j + 1) * 21 + i + 1]);
      m.add_triangle(v[j * 21 + i], v[(j + 1) * 21 + i + 1], v[(j + 1) * 21 + i]);
    }
  std::string ply = tmp("grid.ply");
  {
    PlyWriter w(ply);
    emit_mesh(m, w);
  }
  std::string store = import_store(ply, "grid.mps", 100);
  {
    Selection b(ElementKind::Vertex, std::vector<uint64_t>{});
    {
      ChunkedMesh st = ChunkedMesh::open(store, 1 << 20);
      b = select_boundary(st, ElementKind::Vertex);
      st.save_selection("rim", b);
      st.commit();
    }  // (its writer lock goes with it: the collection below writes)
    Store s = Store::open(store);
    s.collect_garbage();  // the saved selection's file is referenced: it stays
    ASSERT_EQ(s.manifest().selections.size(), 1u);
    EXPECT_TRUE(fs::exists(store + "/" + s.manifest().selections[0].file));
    ChunkedMesh again = ChunkedMesh::open(store, 1 << 20);
    Selection back = again.load_selection("rim");
    EXPECT_TRUE(back == b);
    EXPECT_EQ(count_selected(*again.seam_index(), back), 80u);  // 4 sides of 20 edges
    EXPECT_TRUE(verify_store(store).ok());
    EXPECT_THROW(again.load_selection("none"), InvalidArgument);
  }
  // Flip a byte of the saved selection: verify names it.
  Manifest man = Store::open(store).manifest();
  ASSERT_EQ(man.selections.size(), 1u);
  const std::string f = store + "/" + man.selections[0].file;
  {
    std::fstream io(f, std::ios::in | std::ios::out | std::ios::binary);
    io.seekp(-1, std::ios::end);
    io.put(char(0x5a));
  }
  VerifyReport r = verify_store(store);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.problems[0].find("selection 'rim'"), std::string::npos) << r.problems[0];
  EXPECT_THROW(ChunkedMesh::open(store, 1 << 20).load_selection("rim"), FormatError);
  fs::remove_all(store);
  fs::remove(ply);
}
