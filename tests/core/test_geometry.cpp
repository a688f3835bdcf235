// The point-triangle kernel: exact answers in every Voronoi region, and degenerate triangles.
#include <gtest/gtest.h>

#include "core/geometry.h"

using namespace meshpipe;

TEST(Geometry, ClosestPointInEveryRegion) {
  const Vec3 a(0, 0, 0), b(2, 0, 0), c(0, 2, 0);
  struct Case {
    Vec3 p;
    double d2;
    double w[3];
  } cases[] = {
      {Vec3(0.5, 0.5, 3), 9, {0.5, 0.25, 0.25}},  // inside, above
      {Vec3(-1, -1, 0), 2, {1, 0, 0}},            // vertex a
      {Vec3(3, -1, 0), 2, {0, 1, 0}},             // vertex b
      {Vec3(-1, 3, 0), 2, {0, 0, 1}},             // vertex c
      {Vec3(1, -2, 0), 4, {0.5, 0.5, 0}},         // edge ab
      {Vec3(-2, 1, 0), 4, {0.5, 0, 0.5}},         // edge ac
      {Vec3(2, 2, 0), 2, {0, 0.5, 0.5}},          // edge bc
  };
  for (const Case& k : cases) {
    double w[3];
    const double d2 = closest_point_barycentric(k.p, a, b, c, w);
    EXPECT_NEAR(d2, k.d2, 1e-12);
    EXPECT_NEAR(point_triangle_distance2(k.p, a, b, c), k.d2, 1e-12);
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(w[i], k.w[i], 1e-12);
    EXPECT_NEAR(w[0] + w[1] + w[2], 1.0, 1e-12);
  }
}

TEST(Geometry, DegenerateTrianglesGiveTheDistanceToTheirSides) {
  const Vec3 a(0, 0, 0), b(1, 0, 0), c(2, 0, 0);  // collinear
  double w[3];
  EXPECT_NEAR(closest_point_barycentric(Vec3(1.5, 1, 0), a, b, c, w), 1.0, 1e-12);
  EXPECT_NEAR(closest_point_barycentric(Vec3(3, 0, 0), a, b, c, w), 1.0, 1e-12);
  const Vec3 q(5, 5, 5);  // all three corners in one point
  EXPECT_NEAR(closest_point_barycentric(Vec3(5, 5, 7), q, q, q, w), 4.0, 1e-12);
  EXPECT_NEAR(w[0] + w[1] + w[2], 1.0, 1e-12);
}
