// The lane kernels of render_grey's tiles: the variant this CPU runs against the generic one (the
// same bits), and each against the scalar operations it stands for, written out here: the pinhole
// rays of PinholeRays::direction then normalised, the refinement of gathered lanes, the outputs of
// the per-lane writes, the uv interpolation and the shading's bilinear texture lookup.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "rendering/ray_lanes.hpp"

namespace {

using rtsceres::detail::LaneInputs;
using rtsceres::detail::LaneKernels;

const LaneKernels& generic() { return rtsceres::detail::kGenericLaneKernels; }
const LaneKernels& selected() { return rtsceres::detail::selected_lane_kernels(); }
const LaneKernels* variants[] = {&rtsceres::detail::kGenericLaneKernels, &rtsceres::detail::selected_lane_kernels()};

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }
bool same_bits(float a, float b) { return std::memcmp(&a, &b, sizeof a) == 0; }

TEST(RayLanesImage, PinholeRaysAreTheDirectionsOfEachPixelNormalised) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  for (int trial = 0; trial < 50; ++trial) {
    // A camera: focal lengths, principal point, skew, and a rotation's columns (any three
    // vectors do for the operations compared).
    const double fu = 900 + 300 * unit(rng), fv = 900 + 300 * unit(rng), cu = 640 + 5 * unit(rng),
                 cv = 480 + 5 * unit(rng), skew = trial % 2 ? 0.0 : 0.01 * unit(rng);
    const double inv_fu = 1.0 / fu, inv_fv = 1.0 / fv;
    double r0[3], r1[3], r2[3];
    for (int c = 0; c < 3; ++c) r0[c] = unit(rng), r1[c] = unit(rng), r2[c] = unit(rng);
    const double du = trial % 3 ? 0.0 : 0.25 * unit(rng), dv = trial % 3 ? 0.0 : 0.25 * unit(rng);
    const int x0 = 4 * (trial * 37 % 320), y0 = 4 * (trial * 11 % 240);
    double columns[4], rows[16];
    for (int c = 0; c < 4; ++c) columns[c] = static_cast<double>(x0 + c) + du - cu;
    for (int r = 0; r < 4; ++r) {
      const double yn = (static_cast<double>(y0 + r) + dv - cv) * inv_fv;
      rows[4 * r] = skew * yn, rows[4 * r + 1] = yn * r1[0], rows[4 * r + 2] = yn * r1[1], rows[4 * r + 3] = yn * r1[2];
    }
    const rtsceres::detail::PinholeTile tile{columns, rows, inv_fu, {r0[0], r0[1], r0[2]}, {r2[0], r2[1], r2[2]}};
    for (const std::size_t lanes : {4u, 8u, 16u}) {
      // The reference: PinholeRays::direction's operations per pixel, then the casters' normalise.
      std::vector<double> ref(6 * lanes), inv_ref(lanes);
      std::vector<float> ref_f(3 * lanes);
      for (std::size_t k = 0; k < lanes; ++k) {
        const double u = static_cast<double>(x0 + static_cast<int>(k % 4)) + du,
                     v = static_cast<double>(y0 + static_cast<int>(k / 4)) + dv;
        const double yn = (v - cv) * inv_fv, xn = (u - cu - skew * yn) * inv_fu;
        for (int c = 0; c < 3; ++c) ref[(3 + c) * lanes + k] = xn * r0[c] + yn * r1[c] + r2[c];
      }
      ASSERT_TRUE(generic().normalise(ref.data(), lanes, inv_ref.data()));
      generic().to_float(ref.data() + 3 * lanes, 3 * lanes, ref_f.data());
      for (const LaneKernels* kernels : variants) {
        std::vector<double> d(3 * lanes), inv(lanes);
        std::vector<float> f(3 * lanes);
        ASSERT_TRUE(kernels->pinhole_rays(tile, lanes, d.data(), inv.data(), f.data()));
        for (std::size_t i = 0; i < 3 * lanes; ++i) {
          ASSERT_TRUE(same_bits(d[i], ref[3 * lanes + i])) << "direction " << i << " of " << lanes;
          ASSERT_TRUE(same_bits(f[i], ref_f[i])) << "float " << i << " of " << lanes;
        }
        for (std::size_t k = 0; k < lanes; ++k) ASSERT_TRUE(same_bits(inv[k], inv_ref[k])) << k;
      }
    }
  }
}

TEST(RayLanesImage, PinholeRaysReportALengthOutOfRange) {
  const double columns[4] = {1e200, 0.0, 0.0, 0.0}, rows[4] = {0.0, 0.0, 0.0, 0.0};
  const rtsceres::detail::PinholeTile tile{columns, rows, 1.0, {1.0, 0.0, 0.0}, {0.0, 0.0, 1.0}};
  for (const LaneKernels* kernels : variants) {
    double d[12], inv[4];
    float f[12];
    EXPECT_FALSE(kernels->pinhole_rays(tile, 4, d, inv, f));
    EXPECT_EQ(d[0], 1e200);   // left unnormalised for the caller's scaled path
    EXPECT_EQ(d[8], 1.0);
  }
}

TEST(RayLanesImage, RefiningLanesOnOneTriangleGivesTheGatheredRefinementsBits) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  constexpr std::size_t n = 16;
  for (int trial = 0; trial < 200; ++trial) {
    double frame[12];
    for (double& x : frame) x = unit(rng);
    frame[2] += 8.0;   // the triangle ahead of the rays
    if (trial % 10 == 0)   // a grazing case: e2 along the rays' mean direction, e1 parallel to it
      for (int c = 0; c < 3; ++c) frame[3 + c] = frame[6 + c] = frame[c];
    std::vector<double> rays(6 * n), tri(9 * n);
    std::vector<float> tf(n), uf(n), vf(n);
    for (std::size_t k = 0; k < n; ++k) {
      for (int c = 0; c < 3; ++c) rays[c * n + k] = 0.1 * unit(rng);
      double d[3] = {0.2 * unit(rng), 0.2 * unit(rng), 1.0};
      const double len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
      for (int c = 0; c < 3; ++c) rays[(3 + c) * n + k] = d[c] / len;
      for (int i = 0; i < 9; ++i) tri[i * n + k] = frame[i];
      tf[k] = 8.0f + 0.1f * static_cast<float>(k), uf[k] = 0.25f, vf[k] = 0.5f;
    }
    const double* r = rays.data();
    const double* g = tri.data();
    const LaneInputs in{r,         r + n,     r + 2 * n, r + 3 * n, r + 4 * n, r + 5 * n, g,         g + n,     g + 2 * n,
                        g + 3 * n, g + 4 * n, g + 5 * n, g + 6 * n, g + 7 * n, g + 8 * n, tf.data(), uf.data(), vf.data()};
    std::vector<double> t0(n), b10(n), b20(n);
    generic().refine(in, n, t0.data(), b10.data(), b20.data());
    for (const LaneKernels* kernels : variants)
      for (const std::size_t lanes : {4u, 8u, 16u}) {
        // `lanes` rays: the first lanes of each array (the rays' layout for that width).
        std::vector<double> sub(6 * lanes);
        for (int c = 0; c < 6; ++c)
          for (std::size_t k = 0; k < lanes; ++k) sub[c * lanes + k] = rays[c * n + k];
        std::vector<double> t(lanes), b1(lanes), b2(lanes);
        kernels->refine_one(sub.data(), frame, tf.data(), uf.data(), vf.data(), lanes, t.data(), b1.data(), b2.data());
        for (std::size_t k = 0; k < lanes; ++k) {
          ASSERT_TRUE(same_bits(t[k], t0[k])) << trial << " " << k;
          ASSERT_TRUE(same_bits(b1[k], b10[k])) << trial << " " << k;
          ASSERT_TRUE(same_bits(b2[k], b20[k])) << trial << " " << k;
        }
      }
  }
}

TEST(RayLanesImage, WritesTileRowsOfHitsAndMisses) {
  constexpr unsigned kMiss = ~0u;
  constexpr std::size_t lanes = 8, stride = 10, band_stride = 7;
  const unsigned geometry[lanes] = {0, kMiss, 3, 3, kMiss, kMiss, 1, 0};
  double t[lanes], axial[lanes];
  for (std::size_t k = 0; k < lanes; ++k) t[k] = 2.0 + static_cast<double>(k), axial[k] = 0.5 + 0.01 * k;
  t[1] = std::numeric_limits<double>::quiet_NaN();   // a miss's distance is never read
  for (const LaneKernels* kernels : variants) {
    std::vector<std::int32_t> band(2 * band_stride, 99), hit(2 * stride, 99);
    std::vector<double> distance(2 * stride, 99.0), depth(2 * stride, 99.0);
    kernels->write_tile(geometry, t, axial, lanes, {band.data(), band_stride, hit.data(), distance.data(), depth.data(), stride});
    for (std::size_t k = 0; k < lanes; ++k) {
      const std::size_t b = (k / 4) * band_stride + k % 4, i = (k / 4) * stride + k % 4;
      const bool miss = geometry[k] == kMiss;
      EXPECT_EQ(band[b], miss ? -1 : static_cast<std::int32_t>(geometry[k])) << k;
      EXPECT_EQ(hit[i], band[b]) << k;
      EXPECT_EQ(distance[i], miss ? std::numeric_limits<double>::infinity() : t[k]) << k;
      EXPECT_TRUE(same_bits(depth[i], miss ? std::numeric_limits<double>::infinity() : t[k] * axial[k])) << k;
    }
    EXPECT_EQ(band[4], 99);   // nothing between the rows
    EXPECT_EQ(distance[5], 99.0);
    std::vector<std::int32_t> only(2 * band_stride, 99);   // the image's outputs not asked
    kernels->write_tile(geometry, t, axial, lanes, {only.data(), band_stride, nullptr, nullptr, nullptr, stride});
    EXPECT_EQ(only, band);
  }
}

TEST(RayLanesImage, InterpolatesTheTexureCoordinatesOfOneTriangle) {
  const double uv[6] = {0.1, 0.2, 0.9, 0.25, 0.3, 0.8};
  constexpr std::size_t lanes = 8, stride = 12;
  double b1[lanes], b2[lanes];
  for (std::size_t k = 0; k < lanes; ++k) b1[k] = 0.05 * k, b2[k] = 0.6 - 0.07 * k;
  for (const LaneKernels* kernels : variants) {
    std::vector<double> st(2 * stride, 99.0);
    kernels->texture_one(b1, b2, uv, lanes, st.data(), stride);
    for (std::size_t k = 0; k < lanes; ++k) {
      const double* p = st.data() + (k / 4) * stride + 2 * (k % 4);
      const double w0 = 1.0 - b1[k] - b2[k];
      EXPECT_TRUE(same_bits(p[0], w0 * uv[0] + b1[k] * uv[2] + b2[k] * uv[4])) << k;
      EXPECT_TRUE(same_bits(p[1], w0 * uv[1] + b1[k] * uv[3] + b2[k] * uv[5])) << k;
      EXPECT_NEAR(p[0], w0 * 0.1 + b1[k] * 0.9 + b2[k] * 0.3, 1e-15);
    }
    EXPECT_EQ(st[8], 99.0);
  }
}

// textures.py `_bilinear` as the shading wrote it before the kernels, with std::floor.
double bilinear_reference(const std::vector<double>& texels, std::int64_t w, std::int64_t h, double u, double v) {
  const double x = std::min(std::max(u * static_cast<double>(w) - 0.5, 0.0), static_cast<double>(w) - 1.0);
  const double y = std::min(std::max(v * static_cast<double>(h) - 0.5, 0.0), static_cast<double>(h) - 1.0);
  const std::int64_t x0 = std::min(static_cast<std::int64_t>(std::floor(x)), std::max<std::int64_t>(w - 2, 0));
  const std::int64_t y0 = std::min(static_cast<std::int64_t>(std::floor(y)), std::max<std::int64_t>(h - 2, 0));
  const std::int64_t x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  const double fx = x - static_cast<double>(x0), fy = y - static_cast<double>(y0);
  const double* r0 = texels.data() + y0 * w;
  const double* r1 = texels.data() + y1 * w;
  const double top = r0[x0] * (1.0 - fx) + r0[x1] * fx;
  const double bottom = r1[x0] * (1.0 - fx) + r1[x1] * fx;
  return top * (1.0 - fy) + bottom * fy;
}

TEST(RayLanesImage, BilinearLookupsAreTheShadingsToTheBit) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> coordinate(-0.2, 1.2), grey(0.0, 1.0);
  for (const auto& [w, h] : {std::pair<std::int64_t, std::int64_t>{288, 224}, {1, 1}, {1, 5}, {2, 3}, {7, 1}}) {
    std::vector<double> texels(static_cast<std::size_t>(w * h));
    for (double& x : texels) x = grey(rng);
    const rtsceres::detail::TextureLookup texture{texels.data(), w, h};
    constexpr std::size_t n = 203;   // whole groups of four and a remainder
    std::vector<double> st(2 * n);
    for (double& x : st) x = coordinate(rng);
    st[0] = 0.0, st[1] = 1.0, st[2] = 1.0, st[3] = 0.0;   // the corners, exactly
    for (const LaneKernels* kernels : variants) {
      std::vector<double> values(n);
      kernels->bilinear(texture, st.data(), n, values.data());
      for (std::size_t j = 0; j < n; ++j)
        ASSERT_TRUE(same_bits(values[j], bilinear_reference(texels, w, h, st[2 * j], st[2 * j + 1])))
            << w << " x " << h << " pixel " << j;
    }
  }
}

TEST(RayLanesImage, BilinearLookupOfANanCoordinateIsNan) {
  const std::vector<double> texels = {0.0, 0.5, 1.0, 0.25};
  const rtsceres::detail::TextureLookup texture{texels.data(), 2, 2};
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double st[10] = {nan, 0.5, 0.5, nan, 0.25, 0.25, nan, nan, 0.75, 0.75};
  for (const LaneKernels* kernels : variants) {
    double values[5];
    kernels->bilinear(texture, st, 5, values);
    EXPECT_TRUE(std::isnan(values[0]) && std::isnan(values[1]) && std::isnan(values[3]));
    EXPECT_EQ(values[2], bilinear_reference(texels, 2, 2, 0.25, 0.25));
    EXPECT_EQ(values[4], bilinear_reference(texels, 2, 2, 0.75, 0.75));
  }
}

TEST(RayLanesImage, TheVariantsAreTheSameOrThisCpuRunsTheGenericOne) {
  EXPECT_TRUE(&selected() == &generic() || selected().pinhole_rays != generic().pinhole_rays);
}

}  // namespace
