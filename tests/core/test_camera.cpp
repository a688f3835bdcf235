#include "core/camera.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.h"

namespace meshpipe {
namespace {

TEST(Camera, ProjectAndRayAreInversesInBothProjections) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> X(-50, 1330), Y(-50, 770), T(0.1, 30);
  for (bool ortho : {false, true}) {
    Camera c;
    c.eye = Vec3(-2, 4, 9);
    c.target = Vec3(0.5, 0.5, 0);
    c.up = Vec3(0, 1, 0.3);
    c.fov_y = 50;
    c.orthographic = ortho;
    c.validate();
    for (int i = 0; i < 500; ++i) {
      const double x = X(rng), y = Y(rng);
      Vec3 o, d;
      c.ray(x, y, &o, &d);
      EXPECT_NEAR(d.norm(), 1.0, 1e-12);
      double depth = 0;
      const Vec2 s = c.project(o + T(rng) * d, &depth);
      EXPECT_NEAR(s.x(), x, 1e-7);
      EXPECT_NEAR(s.y(), y, 1e-7);
      EXPECT_GT(depth, 0);
    }
  }
}

TEST(Camera, TheImageCentreIsTheTargetAndYGrowsDownwards) {
  Camera c;
  c.eye = Vec3(0, 0, 4);
  c.width = 100;
  c.height = 50;
  const Vec2 centre = c.project(Vec3::Zero());
  EXPECT_EQ(centre, Vec2(50, 25));
  EXPECT_LT(c.project(Vec3(0, 1, 0)).y(), 25);  // world up is image up: smaller y
  EXPECT_GT(c.project(Vec3(1, 0, 0)).x(), 50);
  EXPECT_TRUE(c.rotation().toRotationMatrix().isUnitary(1e-12));
  EXPECT_TRUE((c.rotation() * Vec3(0, 0, -1)).isApprox(c.forward()));
}

TEST(Camera, ValidateNamesWhatIsWrong) {
  auto fails = [](auto change, const char* word) {
    Camera c;
    change(c);
    try {
      c.validate();
      ADD_FAILURE() << word;
    } catch (const InvalidArgument& e) {
      EXPECT_NE(std::string(e.what()).find(word), std::string::npos) << e.what();
    }
  };
  fails([](Camera& c) { c.target = c.eye; }, "same point");
  fails([](Camera& c) { c.up = Vec3(0, 0, -3); }, "parallel");
  fails([](Camera& c) { c.fov_y = 180; }, "fov_y");
  fails([](Camera& c) { c.height = 0; }, "height");
  fails([](Camera& c) { c.far = std::nan(""); }, "far");
  Camera ok;
  EXPECT_NO_THROW(ok.validate());
}

}  // namespace
}  // namespace meshpipe
