// Geometry value types of MeshPipe, on Eigen.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <limits>

namespace meshpipe {

/// 2D, 3D and 4D vectors of doubles: positions, normals, texture coordinates, colors.
/// Positions are held in double so that both float32 and float64 inputs are kept bit for bit.
using Vec2 = Eigen::Matrix<double, 2, 1>;
using Vec3 = Eigen::Matrix<double, 3, 1>;
using Vec4 = Eigen::Matrix<double, 4, 1>;

/// Euclidean distance between two points.
inline double distance(const Vec3& a, const Vec3& b) {
  return (a - b).norm();
}

/// An axis-aligned bounding box; empty when min > max.
struct BBox {
  Vec3 min = Vec3::Constant(std::numeric_limits<double>::infinity());
  Vec3 max = Vec3::Constant(-std::numeric_limits<double>::infinity());
  bool empty() const { return (min.array() > max.array()).any(); }
  void add(const Vec3& p) {
    min = min.cwiseMin(p);
    max = max.cwiseMax(p);
  }
  void add(const BBox& b) {
    min = min.cwiseMin(b.min);
    max = max.cwiseMax(b.max);
  }
  double diagonal() const { return empty() ? 0.0 : (max - min).norm(); }
};

/// The precision positions had in their source file; writers use it to write them back exactly.
enum class Precision : uint8_t { Float32, Float64 };

}  // namespace meshpipe
