// accumulate_grey against closed forms: texel centres and midpoints of a bilinear texture, the
// squares of a checkerboard, the terms of the irradiance, the background and the accumulation.
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

#include "rtsceres/rendering/shading.hpp"

namespace {

using namespace rtsceres;

// A few operations in double precision on values in [0, 1]: a few ulp.
constexpr double kRoundOff = 1e-14;
constexpr double kInf = std::numeric_limits<double>::infinity();

SurfaceShading image_surface(const std::vector<double>& texels, int width, int height, double albedo) {
  SurfaceShading s;
  s.kind = SurfaceShading::Kind::image;
  s.albedo = albedo;
  s.texels = texels.data();
  s.texture_width = width;
  s.texture_height = height;
  return s;
}

TEST(Shading, BilinearImageTextureAtTexelCentresMidpointsAndBorders) {
  const std::vector<double> texels = {0.0, 0.2, 0.4, 0.6, 0.8, 1.0};   // 3 wide, 2 high
  const std::vector<SurfaceShading> surfaces = {image_surface(texels, 3, 2, 0.5)};
  // (s, t): texel (0, 1)'s centre, between texels (1, 1) and (1, 2), the middle of all four of
  // columns 0-1, and beyond the top-left corner (clamped to texel (0, 0)).
  const std::vector<double> st = {1.5 / 3, 0.5 / 2, 2.0 / 3, 1.5 / 2, 1.0 / 3, 0.5, -0.3, -1.0};
  const std::vector<std::int32_t> hit = {0, 0, 0, 0};
  std::vector<double> out(4, 0.0);
  HitBuffers hits;
  hits.hit = hit.data();
  hits.texture = st.data();
  accumulate_grey(surfaces, 0.0, nullptr, hits, 4, out.data());
  EXPECT_NEAR(out[0], 0.5 * 0.2, kRoundOff);
  EXPECT_NEAR(out[1], 0.5 * 0.9, kRoundOff);
  EXPECT_NEAR(out[2], 0.5 * (0.0 + 0.2 + 0.6 + 0.8) / 4, kRoundOff);
  EXPECT_NEAR(out[3], 0.0, kRoundOff);
}

TEST(Shading, CheckerboardSquaresBackgroundAndAccumulation) {
  SurfaceShading board;
  board.kind = SurfaceShading::Kind::checker;
  board.albedo = 0.8;
  board.columns = 4;
  board.rows = 3;
  board.dark = 0.1;
  board.light = 0.9;
  SurfaceShading plain;
  plain.albedo = 0.3;
  const std::vector<SurfaceShading> surfaces = {board, plain};
  // square (0, 0) (dark), square (0, 1) (light), the corner s = t = 1 (clamped into square (2, 3):
  // light), plain, miss
  const std::vector<double> st = {0.1, 0.1, 0.3, 0.1, 1.0, 1.0, 0.5, 0.5, 0.0, 0.0};
  const std::vector<std::int32_t> hit = {0, 0, 0, 1, -1};
  std::vector<double> out(5, 1.0);
  HitBuffers hits;
  hits.hit = hit.data();
  hits.texture = st.data();
  accumulate_grey(surfaces, 0.25, nullptr, hits, 5, out.data());
  EXPECT_DOUBLE_EQ(out[0], 1.0 + 0.8 * 0.1);
  EXPECT_DOUBLE_EQ(out[1], 1.0 + 0.8 * 0.9);
  EXPECT_DOUBLE_EQ(out[2], 1.0 + 0.8 * 0.9);
  EXPECT_DOUBLE_EQ(out[3], 1.0 + 0.3);
  EXPECT_DOUBLE_EQ(out[4], 1.0 + 0.25);
}

TEST(Shading, IrradianceOfSunAmbientAndHeadlightWithFalloff) {
  SurfaceShading plain;
  plain.albedo = 0.5;
  LightingTerms light;
  light.ambient = 0.1;
  light.sun = 0.6;
  light.headlight = 0.4;
  light.headlight_distance = 5.0;
  // facing the sun, turned away from it, and a miss (not lit)
  const std::vector<double> normal = {0.0, 0.0, 1.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0};
  const std::vector<double> cosine = {0.5, 1.0, 0.0}, distance = {10.0, 5.0, kInf};
  const std::vector<std::int32_t> hit = {0, 0, -1};
  std::vector<double> out(3, 0.0);
  HitBuffers hits;
  hits.hit = hit.data();
  hits.normal = normal.data();
  hits.cosine = cosine.data();
  hits.distance = distance.data();
  accumulate_grey({plain}, 0.7, &light, hits, 3, out.data());
  EXPECT_NEAR(out[0], 0.5 * (0.1 + 0.6 + 0.4 * 0.5 * 0.25), kRoundOff);
  EXPECT_NEAR(out[1], 0.5 * (0.1 + 0.4), kRoundOff);
  EXPECT_DOUBLE_EQ(out[2], 0.7);
}

TEST(Shading, RefusesMissingBuffersAndHitsOutsideTheSurfaces) {
  SurfaceShading board;
  board.kind = SurfaceShading::Kind::checker;
  const std::vector<std::int32_t> hit = {1};
  std::vector<double> out(1, 0.0);
  HitBuffers hits;
  hits.hit = hit.data();
  EXPECT_THROW(accumulate_grey({board}, 0.0, nullptr, hits, 1, out.data()), std::invalid_argument);
  EXPECT_THROW(accumulate_grey({SurfaceShading{}}, 0.0, nullptr, hits, 1, out.data()), std::invalid_argument);
  LightingTerms sun;
  sun.sun = 1.0;
  EXPECT_THROW(accumulate_grey({SurfaceShading{}}, 0.0, &sun, hits, 1, out.data()), std::invalid_argument);
}

}  // namespace
