// Camera: a pinhole (perspective) or orthographic view, the input of the camera selections
// (lasso, click, pick) and of the viewer. Screen coordinates are pixels with the origin at the
// top-left corner of the image, x to the right and y down, pixel centres at +0.5 (GLFW's cursor
// convention): the image spans [0, width] x [0, height]. The camera looks from `eye` towards
// `target`, `up` giving the image's upward direction (it need not be orthogonal to the view
// direction, only not parallel to it). In camera space (as OpenGL's) the camera looks down -z
// with +y up and +x to the right.
#pragma once

#include <Eigen/Geometry>

#include "core/types.h"

namespace meshpipe {

struct Camera {
  Vec3 eye{0, 0, 1};
  Vec3 target{0, 0, 0};
  Vec3 up{0, 1, 0};
  /// Vertical field of view in degrees, in (0, 180) (perspective only).
  double fov_y = 45.0;
  /// Image size in pixels, > 0.
  int width = 1280, height = 720;
  /// Clipping distances along the view direction; 0 = fitted to what is looked at (the
  /// selections fit them to the mesh's bounds).
  double near = 0, far = 0;
  bool orthographic = false;
  /// Height of the orthographic view volume in world units; 0 = the height the perspective
  /// view has at the target's distance (2 |target - eye| tan(fov_y / 2)).
  double ortho_height = 0;

  /// @throws InvalidArgument naming the field: a non-finite value, eye == target, up parallel
  ///         to the view direction or zero, fov_y outside (0, 180), width or height < 1,
  ///         negative near/far, far <= near when both are set, negative ortho_height
  void validate() const;

  /// Unit view direction (from eye towards target).
  Vec3 forward() const;
  /// Unit image-right direction (forward x up).
  Vec3 right() const;
  /// Unit image-up direction, orthogonal to forward and right.
  Vec3 true_up() const;
  /// The camera-to-world rotation: maps camera space (-z forward, +y up) to the world.
  Eigen::Quaterniond rotation() const;
  /// The orthographic view height in world units (ortho_height, or its default).
  double view_height() const;

  /// Screen position (pixels) of world point `p`; `depth` (if given) gets its distance along
  /// the view direction from the eye (<= 0: behind the eye; a perspective projection of such a
  /// point is meaningless and returned as NaN).
  Vec2 project(const Vec3& p, double* depth = nullptr) const;
  /// The ray through screen point (x, y): perspective, from the eye; orthographic, from the
  /// point of the plane through the eye that projects there. `direction` is unit length.
  void ray(double x, double y, Vec3* origin, Vec3* direction) const;

  bool operator==(const Camera& o) const;
  bool operator!=(const Camera& o) const { return !(*this == o); }
};

}  // namespace meshpipe
