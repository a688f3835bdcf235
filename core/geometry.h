// Small geometric kernels shared by the ops (simplification guards, surface comparison).
#pragma once

#include <algorithm>
#include <limits>

#include "core/types.h"

namespace meshpipe {

/// The closest point of the triangle (a, b, c) to `p` as barycentric weights `w` (of a, b, c;
/// they sum to 1); returns the squared distance. Exact for any triangle (degenerate ones
/// included), by the Voronoi-region method of C. Ericson, "Real-Time Collision Detection",
/// 2005, section 5.1.5.
inline double closest_point_barycentric(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c,
                                        double w[3]) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  auto done = [&](double wa, double wb, double wc) {
    w[0] = wa, w[1] = wb, w[2] = wc;
    return (p - (wa * a + wb * b + wc * c)).squaredNorm();
  };
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return done(1, 0, 0);
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return done(0, 1, 0);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double t = d1 / (d1 - d3);
    return done(1 - t, t, 0);
  }
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return done(0, 0, 1);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double t = d2 / (d2 - d6);
    return done(1 - t, 0, t);
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return done(0, 1 - t, t);
  }
  const double den = va + vb + vc;
  if (!(den > 0)) {  // degenerate (no area): the closest of the three sides
    double best = std::numeric_limits<double>::infinity(), bw[3] = {1, 0, 0};
    const Vec3* q[3] = {&a, &b, &c};
    for (int i = 0; i < 3; ++i) {
      const Vec3 &x = *q[i], &y = *q[(i + 1) % 3];
      const Vec3 e = y - x;
      const double l = e.squaredNorm();
      const double t = l > 0 ? std::clamp((p - x).dot(e) / l, 0.0, 1.0) : 0.0;
      const double d = (p - (x + t * e)).squaredNorm();
      if (d < best) {
        best = d;
        bw[0] = bw[1] = bw[2] = 0;
        bw[i] = 1 - t;
        bw[(i + 1) % 3] = t;
      }
    }
    return done(bw[0], bw[1], bw[2]);
  }
  const double v = vb / den, x = vc / den;
  return done(1 - v - x, v, x);
}

/// Squared distance from `p` to the triangle (a, b, c).
inline double point_triangle_distance2(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  double w[3];
  return closest_point_barycentric(p, a, b, c, w);
}

/// The Morton (Z-order) code of cell (x, y, z): their low 21 bits interleaved, x's lowest.
/// Cells close in space get close codes: sorting by it gives a spatial order.
inline uint64_t morton_code(uint32_t x, uint32_t y, uint32_t z) {
  auto spread = [](uint64_t v) {  // the 21 bits of v at every third position
    v &= 0x1fffff;
    v = (v | v << 32) & 0x1f00000000ffffull;
    v = (v | v << 16) & 0x1f0000ff0000ffull;
    v = (v | v << 8) & 0x100f00f00f00f00full;
    v = (v | v << 4) & 0x10c30c30c30c30c3ull;
    v = (v | v << 2) & 0x1249249249249249ull;
    return v;
  };
  return spread(x) | spread(y) << 1 | spread(z) << 2;
}

}  // namespace meshpipe
