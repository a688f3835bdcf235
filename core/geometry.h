// Small geometric kernels shared by the ops (simplification guards, surface comparison).
#pragma once

#include "core/types.h"

namespace meshpipe {

/// Squared distance from `p` to the triangle (a, b, c), exact for any triangle (degenerate ones
/// included), by the Voronoi-region method of C. Ericson, "Real-Time Collision Detection",
/// 2005, section 5.1.5.
inline double point_triangle_distance2(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return ap.squaredNorm();
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return bp.squaredNorm();
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return (ap - (d1 / (d1 - d3)) * ab).squaredNorm();
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return cp.squaredNorm();
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return (ap - (d2 / (d2 - d6)) * ac).squaredNorm();
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return (bp - ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b)).squaredNorm();
  const double den = 1.0 / (va + vb + vc);
  const double v = vb * den, w = vc * den;
  return (ap - ab * v - ac * w).squaredNorm();
}

/// The closest point of the triangle (a, b, c) to `p` as barycentric weights `w` (of a, b, c;
/// they sum to 1); returns the squared distance. Same method as point_triangle_distance2.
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
  if (!(den > 0)) return done(1, 0, 0);  // degenerate: a is as good as any
  const double v = vb / den, x = vc / den;
  return done(1 - v - x, v, x);
}

}  // namespace meshpipe
