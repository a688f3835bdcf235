#include "core/camera.h"

#include <cmath>
#include <string>

#include "core/error.h"

namespace meshpipe {

namespace {
constexpr double kPi = 3.14159265358979323846;

bool finite(const Vec3& v) {
  return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z());
}

[[noreturn]] void bad(const std::string& what) {
  throw InvalidArgument("camera: " + what);
}
}  // namespace

void Camera::validate() const {
  if (!finite(eye)) bad("eye is not finite");
  if (!finite(target)) bad("target is not finite");
  if (!finite(up)) bad("up is not finite");
  const Vec3 d = target - eye;
  if (!(d.norm() > 0)) bad("eye and target are the same point: no view direction");
  if (!(up.norm() > 0)) bad("up is the zero vector");
  if (!(d.normalized().cross(up.normalized()).norm() > 1e-9))
    bad("up is parallel to the view direction (target - eye)");
  if (!(fov_y > 0 && fov_y < 180)) bad("fov_y must be in (0, 180) degrees");
  if (width < 1 || height < 1) bad("width and height must be at least 1 pixel");
  if (!(std::isfinite(near) && near >= 0)) bad("near must be 0 (fitted) or positive");
  if (!(std::isfinite(far) && far >= 0)) bad("far must be 0 (fitted) or positive");
  if (near > 0 && far > 0 && !(far > near)) bad("far must be beyond near");
  if (!(std::isfinite(ortho_height) && ortho_height >= 0))
    bad("ortho_height must be 0 (from fov_y and the target's distance) or positive");
}

Vec3 Camera::forward() const {
  return (target - eye).normalized();
}

Vec3 Camera::right() const {
  return forward().cross(up).normalized();
}

Vec3 Camera::true_up() const {
  return right().cross(forward());
}

Eigen::Quaterniond Camera::rotation() const {
  Eigen::Matrix3d m;
  m.col(0) = right();
  m.col(1) = true_up();
  m.col(2) = -forward();
  return Eigen::Quaterniond(m).normalized();
}

double Camera::view_height() const {
  if (ortho_height > 0) return ortho_height;
  return 2.0 * (target - eye).norm() * std::tan(fov_y * kPi / 360.0);
}

Vec2 Camera::project(const Vec3& p, double* depth) const {
  const Vec3 f = forward(), r = right(), u = true_up();
  const Vec3 d = p - eye;
  const double z = d.dot(f), xc = d.dot(r), yc = d.dot(u);
  if (depth) *depth = z;
  const double aspect = double(width) / double(height);
  double nx, ny;
  if (orthographic) {
    const double h = view_height();
    nx = xc / (0.5 * h * aspect);
    ny = yc / (0.5 * h);
  } else {
    if (!(z > 0)) return Vec2::Constant(std::numeric_limits<double>::quiet_NaN());
    const double t = std::tan(fov_y * kPi / 360.0);
    nx = xc / (z * t * aspect);
    ny = yc / (z * t);
  }
  return Vec2(0.5 * (nx + 1.0) * width, 0.5 * (1.0 - ny) * height);
}

void Camera::ray(double x, double y, Vec3* origin, Vec3* direction) const {
  const Vec3 f = forward(), r = right(), u = true_up();
  const double aspect = double(width) / double(height);
  const double nx = 2.0 * x / width - 1.0, ny = 1.0 - 2.0 * y / height;
  if (orthographic) {
    const double h = view_height();
    *origin = eye + (nx * 0.5 * h * aspect) * r + (ny * 0.5 * h) * u;
    *direction = f;
  } else {
    const double t = std::tan(fov_y * kPi / 360.0);
    *origin = eye;
    *direction = (f + (nx * t * aspect) * r + (ny * t) * u).normalized();
  }
}

bool Camera::operator==(const Camera& o) const {
  return eye == o.eye && target == o.target && up == o.up && fov_y == o.fov_y && width == o.width &&
         height == o.height && near == o.near && far == o.far && orthographic == o.orthographic &&
         ortho_height == o.ortho_height;
}

}  // namespace meshpipe
