// The double-precision refinement of ray hits, lane by lane: the variant this CPU runs against the
// generic one (the same bits), and against hits whose distance and barycentrics are known by
// construction.
#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "rendering/lane_refinement.hpp"

namespace {

using rtsceres::detail::LaneInputs;

// Round-off of a hit 10-200 m away on a triangle of ~1 m edges: a few ulps of 200 m (3e-14 m) times
// the condition of the 3 x 3 solve for the incidences and triangle shapes drawn below (|cos| >= 0.2,
// edges at least ~17 degrees apart: below 1e2).
constexpr double kDistanceTolerance = 1e-11;   // m
constexpr double kBarycentricTolerance = 1e-11;

struct Lanes {
  explicit Lanes(std::size_t n) : d(15, std::vector<double>(n)), f(3, std::vector<float>(n)) {}
  LaneInputs inputs() const {
    return {d[0].data(), d[1].data(), d[2].data(), d[3].data(), d[4].data(), d[5].data(), d[6].data(), d[7].data(),
            d[8].data(), d[9].data(), d[10].data(), d[11].data(), d[12].data(), d[13].data(), d[14].data(),
            f[0].data(), f[1].data(), f[2].data()};
  }
  std::vector<std::vector<double>> d;   // ox oy oz dx dy dz v0 (3) e1 (3) e2 (3)
  std::vector<std::vector<float>> f;    // Embree's t, u, v
};

// n rays from near the origin to a random point of a random triangle 10-200 m away (true
// barycentrics b1, b2 and distance kept), every eighth one grazing its triangle's plane.
double dot(const double* a, const double* b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
void cross(const double* a, const double* b, double* c) {
  c[0] = a[1] * b[2] - a[2] * b[1], c[1] = a[2] * b[0] - a[0] * b[2], c[2] = a[0] * b[1] - a[1] * b[0];
}

Lanes random_lanes(std::size_t n, std::vector<double>& t, std::vector<double>& b1,
                   std::vector<double>& b2) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> unit(-1.0, 1.0), range(10.0, 200.0), bary(0.05, 0.45);
  Lanes l(n);
  t.resize(n), b1.resize(n), b2.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double o[3] = {0.3 * unit(rng), 0.3 * unit(rng), 1.5 + 0.3 * unit(rng)};
    double aim[3] = {unit(rng), unit(rng), unit(rng)};
    const double r = range(rng) / std::sqrt(aim[0] * aim[0] + aim[1] * aim[1] + aim[2] * aim[2]);
    const double p[3] = {o[0] + r * aim[0], o[1] + r * aim[1], o[2] + r * aim[2]};
    const bool grazing = i % 8 == 3;
    double d[3], e1[3], e2[3], nrm[3];
    for (int c = 0; c < 3; ++c) d[c] = p[c] - o[c];
    for (;;) {   // a well-shaped triangle, not too oblique to the ray (unless grazing)
      for (int c = 0; c < 3; ++c) e1[c] = unit(rng), e2[c] = unit(rng);
      cross(e1, e2, nrm);
      const double area = std::sqrt(dot(nrm, nrm)), l1 = std::sqrt(dot(e1, e1)), l2 = std::sqrt(dot(e2, e2));
      if (area < 0.3 * l1 * l2) continue;
      if (grazing || std::abs(dot(d, nrm)) >= 0.2 * area * std::sqrt(dot(d, d))) break;
    }
    const double u = bary(rng), v = bary(rng);
    if (grazing) cross(e1, nrm, d);   // along the plane: e1 x (e1 x e2) lies in it
    const double len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    for (int c = 0; c < 3; ++c) {
      l.d[c][i] = o[c];
      l.d[3 + c][i] = d[c] / len;
      l.d[6 + c][i] = p[c] - u * e1[c] - v * e2[c];   // v0: p = v0 + u e1 + v e2
      l.d[9 + c][i] = e1[c];
      l.d[12 + c][i] = e2[c];
    }
    l.f[0][i] = static_cast<float>(len) * 1.0001f, l.f[1][i] = static_cast<float>(u) + 1e-4f,
    l.f[2][i] = static_cast<float>(v) - 1e-4f;   // Embree's answers, off by single-precision-like errors
    t[i] = grazing ? -1.0 : len, b1[i] = u, b2[i] = v;
  }
  return l;
}

TEST(LaneRefinement, TheVariantForThisCpuGivesTheGenericBits) {
  std::vector<double> t, b1, b2;
  const std::size_t n = 4096;
  const Lanes l = random_lanes(n, t, b1, b2);
  std::vector<double> ta(n), b1a(n), b2a(n), tb(n), b1b(n), b2b(n);
  rtsceres::detail::refine_lanes_generic(l.inputs(), n, ta.data(), b1a.data(), b2a.data());
  rtsceres::detail::selected_lane_refinement()(l.inputs(), n, tb.data(), b1b.data(), b2b.data());
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  if (__builtin_cpu_supports("avx2")) {
    EXPECT_NE(rtsceres::detail::selected_lane_refinement(), &rtsceres::detail::refine_lanes_generic)
        << "an AVX2 CPU should run the AVX2 variant";
  }
#endif
  EXPECT_EQ(std::memcmp(ta.data(), tb.data(), n * sizeof(double)), 0);
  EXPECT_EQ(std::memcmp(b1a.data(), b1b.data(), n * sizeof(double)), 0);
  EXPECT_EQ(std::memcmp(b2a.data(), b2b.data(), n * sizeof(double)), 0);
}

TEST(LaneRefinement, FindsTheConstructedHitsAndKeepsEmbreesAnswerWhenGrazing) {
  std::vector<double> t, b1, b2;
  const std::size_t n = 4096;
  const Lanes l = random_lanes(n, t, b1, b2);
  std::vector<double> to(n), b1o(n), b2o(n);
  rtsceres::detail::selected_lane_refinement()(l.inputs(), n, to.data(), b1o.data(), b2o.data());
  int grazing = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (t[i] < 0) {   // grazing: Embree's single-precision answer, exactly
      ++grazing;
      EXPECT_EQ(to[i], static_cast<double>(l.f[0][i])) << i;
      EXPECT_EQ(b1o[i], static_cast<double>(l.f[1][i])) << i;
      EXPECT_EQ(b2o[i], static_cast<double>(l.f[2][i])) << i;
      continue;
    }
    EXPECT_NEAR(to[i], t[i], kDistanceTolerance) << i;
    EXPECT_NEAR(b1o[i], b1[i], kBarycentricTolerance) << i;
    EXPECT_NEAR(b2o[i], b2[i], kBarycentricTolerance) << i;
  }
  EXPECT_EQ(grazing, static_cast<int>(n / 8));
}

}  // namespace
