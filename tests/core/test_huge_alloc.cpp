// The huge-page allocator and reserve_huge: what callers rely on (contents kept, values given
// are values, big blocks 2 MiB aligned, property arrays and their copies the same bytes).
#include <gtest/gtest.h>

#include <cstdint>
#include <numeric>
#include <vector>

#include "core/halfedge_mesh.h"
#include "core/huge_alloc.h"

using namespace meshpipe;

TEST(HugeAlloc, BigBlocksAreAlignedAndValuesGivenAreKept) {
  const size_t n = (size_t(3) << 20) / sizeof(uint32_t);  // 3 MiB: mapped
  HugeVector<uint32_t> a(n, 7u);
  EXPECT_EQ(reinterpret_cast<uintptr_t>(a.data()) % (uintptr_t(2) << 20), 0u);
  for (size_t i = 0; i < n; i += 4099) ASSERT_EQ(a[i], 7u);
  EXPECT_EQ(a.back(), 7u);
  a.assign(n / 2, 3u);  // (a value: written)
  EXPECT_EQ(a.size(), n / 2);
  EXPECT_EQ(a[n / 4], 3u);
  // growing keeps the contents, small and big
  HugeVector<uint64_t> b;
  for (uint64_t i = 0; i < 600000; ++i) b.push_back(i * 3);  // crosses the 1 MiB line
  for (uint64_t i = 0; i < b.size(); i += 997) ASSERT_EQ(b[i], i * 3);
  HugeVector<uint8_t> small(100, 1);
  EXPECT_EQ(small[99], 1);
}

TEST(HugeAlloc, ReserveHugeKeepsContentsAndOnlyGrows) {
  std::vector<double> v(1000);
  std::iota(v.begin(), v.end(), 0.5);
  reserve_huge(v, 10u << 20);  // 80 MiB: advised
  EXPECT_GE(v.capacity(), size_t(10) << 20);
  ASSERT_EQ(v.size(), 1000u);
  for (size_t i = 0; i < v.size(); ++i) ASSERT_EQ(v[i], double(i) + 0.5);
  const double* before = v.data();
  reserve_huge(v, 10);  // never shrinks, never moves
  EXPECT_EQ(v.data(), before);
  std::vector<int> e;
  reserve_huge(e, 5);  // small: a plain reserve
  EXPECT_GE(e.capacity(), 5u);
  EXPECT_TRUE(e.empty());
}

TEST(HugeAlloc, BigMeshPropertiesAndCopiesKeepEveryByte) {
  // a strip big enough that its arrays take the huge-page paths (growth, reserve, copy)
  HalfedgeMesh m;
  const int n = 200000;
  std::vector<Vertex> v;
  for (int i = 0; i <= n; ++i) {
    v.push_back(m.add_vertex(Vec3(i, 0, 0)));
    v.push_back(m.add_vertex(Vec3(i, 1, 0.25 * i)));
  }
  for (int i = 0; i < n; ++i) {
    m.add_triangle(v[2 * i], v[2 * i + 2], v[2 * i + 3]);
    m.add_triangle(v[2 * i], v[2 * i + 3], v[2 * i + 1]);
  }
  auto w = m.vertex_property<double>("w", -1.0);
  for (Vertex x : m.vertices()) w[x] = 0.5 * x.idx();
  const HalfedgeMesh c = m;
  ASSERT_EQ(c.n_vertices(), m.n_vertices());
  ASSERT_EQ(c.n_faces(), m.n_faces());
  EXPECT_TRUE(c.check_topology().ok());
  auto cw = c.get_vertex_property<double>("w");
  ASSERT_TRUE(cw);
  for (Vertex x : c.vertices()) {
    ASSERT_EQ(c.position(x), m.position(x));
    ASSERT_EQ(cw[x], 0.5 * x.idx());
  }
  size_t i = 0;
  for (Face f : c.faces()) {
    std::vector<uint32_t> a, b;
    for (Vertex x : c.vertices(f)) a.push_back(x.idx());
    for (Vertex x : m.vertices(f)) b.push_back(x.idx());
    ASSERT_EQ(a, b) << "face " << i;
    ++i;
  }
}
