// The lane kernels of ray packets: the variant this CPU runs against the generic one (the same
// bits), and the refinement against hits whose distance and barycentrics are known by construction.
#include <algorithm>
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

// Round-off of a hit 10-200 m away on a triangle of ~1 m edges: a few ulps of 200 m (3e-14 m) times
// the condition of the 3 x 3 solve for the incidences and triangle shapes drawn below (|cos| >= 0.2,
// edges at least ~17 degrees apart: below 1e2).
constexpr double kDistanceTolerance = 1e-11;   // m
constexpr double kBarycentricTolerance = 1e-11;
// |d| of a normalised direction: the square root, the division and the products round once each
// (1.5 ulp of 1 together), the check's hypot within 1 ulp: 4 ulp bounds both.
constexpr double kUnitLengthTolerance = 4 * std::numeric_limits<double>::epsilon();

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

TEST(RayLanes, ThisCpuRunsItsWidestVariant) {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  if (__builtin_cpu_supports("avx2")) {
    EXPECT_NE(&selected(), &generic()) << "an AVX2 CPU should run the AVX2 variant";
    return;
  }
#endif
  EXPECT_EQ(&selected(), &generic());
}

TEST(RayLanes, TheRefinementForThisCpuGivesTheGenericBits) {
  std::vector<double> t, b1, b2;
  const std::size_t n = 4096;
  const Lanes l = random_lanes(n, t, b1, b2);
  std::vector<double> ta(n), b1a(n), b2a(n), tb(n), b1b(n), b2b(n);
  for (std::size_t k = 0; k < n; k += 16) {   // packets of the widest width
    LaneInputs in = l.inputs();
    for (const double** p : {&in.ox, &in.oy, &in.oz, &in.dx, &in.dy, &in.dz, &in.v0x, &in.v0y, &in.v0z, &in.e1x,
                             &in.e1y, &in.e1z, &in.e2x, &in.e2y, &in.e2z})
      *p += k;
    in.t += k, in.u += k, in.v += k;
    generic().refine(in, 16, ta.data() + k, b1a.data() + k, b2a.data() + k);
    selected().refine(in, 16, tb.data() + k, b1b.data() + k, b2b.data() + k);
  }
  EXPECT_EQ(std::memcmp(ta.data(), tb.data(), n * sizeof(double)), 0);
  EXPECT_EQ(std::memcmp(b1a.data(), b1b.data(), n * sizeof(double)), 0);
  EXPECT_EQ(std::memcmp(b2a.data(), b2b.data(), n * sizeof(double)), 0);
}

TEST(RayLanes, FindsTheConstructedHitsAndKeepsEmbreesAnswerWhenGrazing) {
  std::vector<double> t, b1, b2;
  const std::size_t n = 4096;
  const Lanes l = random_lanes(n, t, b1, b2);
  std::vector<double> to(n), b1o(n), b2o(n);
  for (std::size_t k = 0; k < n; k += 8) {
    LaneInputs in = l.inputs();
    for (const double** p : {&in.ox, &in.oy, &in.oz, &in.dx, &in.dy, &in.dz, &in.v0x, &in.v0y, &in.v0z, &in.e1x,
                             &in.e1y, &in.e1z, &in.e2x, &in.e2y, &in.e2z})
      *p += k;
    in.t += k, in.u += k, in.v += k;
    selected().refine(in, 8, to.data() + k, b1o.data() + k, b2o.data() + k);
  }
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

// Eight rays in the lanes' layout (ox, oy, oz, dx, dy, dz; 8 each), of lengths from 1e-150 to 1e150.
std::vector<double> eight_rays(std::mt19937& rng) {
  std::uniform_real_distribution<double> unit(-1.0, 1.0), exponent(-150.0, 150.0);
  std::vector<double> r(48);
  for (int k = 0; k < 8; ++k) {
    const double scale = std::pow(10.0, exponent(rng));
    for (int c = 0; c < 3; ++c) r[c * 8 + k] = 100.0 * unit(rng), r[(3 + c) * 8 + k] = scale * unit(rng);
  }
  return r;
}

TEST(RayLanes, ChecksNormalisesAndRoundsAsTheGenericVariant) {
  std::mt19937 rng(5);
  const double bad[] = {std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
                        std::numeric_limits<double>::quiet_NaN()};
  for (int trial = 0; trial < 200; ++trial) {
    std::vector<double> a = eight_rays(rng);
    // Every tenth trial one value non-finite; every tenth (other) one direction zero.
    if (trial % 10 == 3) a[rng() % 48] = bad[trial % 3];
    if (trial % 10 == 7) {
      const int k = static_cast<int>(rng() % 8);
      a[24 + k] = a[32 + k] = a[40 + k] = 0.0;
    }
    const bool expected = trial % 10 != 3 && trial % 10 != 7;
    EXPECT_EQ(generic().valid(a.data(), 8), expected) << trial;
    EXPECT_EQ(selected().valid(a.data(), 8), expected) << trial;
    if (!expected) continue;
    std::vector<double> b = a;
    const std::vector<double> before = a;
    std::vector<double> inv_a(8, -1.0), inv_b(8, -1.0);
    const bool done_a = generic().normalise(a.data(), 8, inv_a.data()),
               done_b = selected().normalise(b.data(), 8, inv_b.data());
    ASSERT_EQ(done_a, done_b) << trial;
    EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(double)), 0) << trial;
    EXPECT_EQ(std::memcmp(inv_a.data(), inv_b.data(), inv_a.size() * sizeof(double)), 0) << trial;
    std::vector<double> c = before;   // no factors asked for: the same directions
    EXPECT_EQ(selected().normalise(c.data(), 8, nullptr), done_b) << trial;
    EXPECT_EQ(std::memcmp(c.data(), b.data(), c.size() * sizeof(double)), 0) << trial;
    if (done_a) {   // the factors are 1 / |d| of the directions before
      for (int k = 0; k < 8; ++k)
        EXPECT_NEAR(inv_a[k] * std::hypot(before[24 + k], std::hypot(before[32 + k], before[40 + k])), 1.0,
                    kUnitLengthTolerance) << trial;
    }
    if (done_a) {   // unit length to round-off, else a squared length left the double range
      for (int k = 0; k < 8; ++k)
        EXPECT_NEAR(std::hypot(a[24 + k], std::hypot(a[32 + k], a[40 + k])), 1.0, kUnitLengthTolerance) << trial;
    } else {
      bool extreme = false;
      for (int k = 0; k < 8; ++k) {
        const double l = std::hypot(b[24 + k], std::hypot(b[32 + k], b[40 + k]));
        extreme |= l > 1e154 || l < 1e-154;
      }
      EXPECT_TRUE(extreme) << trial;
    }
    std::vector<float> fa(48), fb(48);
    generic().to_float(a.data(), 48, fa.data());
    selected().to_float(a.data(), 48, fb.data());
    for (int i = 0; i < 48; ++i) EXPECT_EQ(fa[i], static_cast<float>(a[i])) << i;
    EXPECT_EQ(std::memcmp(fa.data(), fb.data(), fa.size() * sizeof(float)), 0) << trial;
  }
}

// The data-moving kernels, for every packet width: each value where the layout puts it, checked
// against the layout itself (an index formula, not a kernel), on both variants.
TEST(RayLanes, TransposesRayRowsIntoLanes) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> unit(-1e3, 1e3);
  for (const std::size_t lanes : {4, 8, 16}) {
    std::vector<double> o(3 * lanes), d(3 * lanes);
    for (double& x : o) x = unit(rng);
    for (double& x : d) x = unit(rng);
    for (const LaneKernels* kernels : {&generic(), &selected()}) {
      std::vector<double> rays(6 * lanes, std::numeric_limits<double>::quiet_NaN());
      kernels->transpose_rays(o.data(), d.data(), lanes, rays.data());
      for (std::size_t k = 0; k < lanes; ++k)
        for (std::size_t c = 0; c < 3; ++c) {
          EXPECT_EQ(rays[c * lanes + k], o[3 * k + c]) << lanes << " lane " << k << " origin " << c;
          EXPECT_EQ(rays[(3 + c) * lanes + k], d[3 * k + c]) << lanes << " lane " << k << " direction " << c;
        }
    }
  }
}

// The fused preparation of a packet against the four kernels it stands for, run one after another
// on the generic variant: the same verdict, and on success the same bits, for every packet width,
// with bad values, zero directions and lengths whose squares leave the double range mixed in.
TEST(RayLanes, PreparesAPacketAsTheKernelsOneAfterAnother) {
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> unit(-1.0, 1.0), exponent(-200.0, 200.0);
  const double bad[] = {std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
                        std::numeric_limits<double>::quiet_NaN()};
  int prepared = 0, refused = 0;
  for (int trial = 0; trial < 600; ++trial) {
    for (const std::size_t lanes : {4, 8, 16}) {
      std::vector<double> o(3 * lanes), d(3 * lanes);
      // Most trials of ordinary lengths (1e-3 .. 1e3); every fifth with lengths up to 1e+-200.
      const double spread = trial % 5 == 0 ? 200.0 : 3.0;
      for (std::size_t k = 0; k < lanes; ++k) {
        const double scale = std::pow(10.0, spread * unit(rng));
        for (std::size_t c = 0; c < 3; ++c) o[3 * k + c] = 100.0 * unit(rng), d[3 * k + c] = scale * unit(rng);
      }
      if (trial % 7 == 3) (rng() % 2 ? o : d)[rng() % (3 * lanes)] = bad[trial % 3];
      if (trial % 7 == 5) {
        const std::size_t k = rng() % lanes;
        d[3 * k] = d[3 * k + 1] = d[3 * k + 2] = 0.0;
      }
      std::vector<double> want(6 * lanes);
      std::vector<float> want_f(6 * lanes, -1.0f);
      generic().transpose_rays(o.data(), d.data(), lanes, want.data());
      const bool expected = generic().valid(want.data(), lanes) && generic().normalise(want.data(), lanes, nullptr);
      if (expected) generic().to_float(want.data(), 6 * lanes, want_f.data());
      (expected ? prepared : refused) += 1;
      for (const LaneKernels* kernels : {&generic(), &selected()}) {
        std::vector<double> rays(6 * lanes, -1.0);
        std::vector<float> f(6 * lanes, -1.0f);
        const bool done = kernels->prepare_rays(o.data(), d.data(), lanes, rays.data(), f.data(), f.data() + 3 * lanes);
        ASSERT_EQ(done, expected) << trial << " lanes " << lanes;
        if (!done) continue;
        EXPECT_EQ(std::memcmp(rays.data(), want.data(), rays.size() * sizeof(double)), 0) << trial << " " << lanes;
        EXPECT_EQ(std::memcmp(f.data(), want_f.data(), f.size() * sizeof(float)), 0) << trial << " " << lanes;
      }
    }
  }
  // Both outcomes were exercised.
  EXPECT_GT(prepared, 1000);
  EXPECT_GT(refused, 300);
}

TEST(RayLanes, GathersTriangleFramesIntoLanes) {
  std::mt19937 rng(19);
  std::uniform_real_distribution<double> unit(-1e3, 1e3);
  std::vector<double> table(12 * 50);
  for (double& x : table) x = unit(rng);
  for (const std::size_t lanes : {4, 8, 16}) {
    std::vector<const double*> frames(lanes);
    for (auto& f : frames) f = table.data() + 12 * (rng() % 50);   // repeats and any order, as hits come
    for (const LaneKernels* kernels : {&generic(), &selected()}) {
      std::vector<double> tri(9 * lanes), nx(lanes), ny(lanes), nz(lanes);
      kernels->gather_frames(frames.data(), lanes, tri.data(), nx.data(), ny.data(), nz.data());
      for (std::size_t k = 0; k < lanes; ++k) {
        for (std::size_t i = 0; i < 9; ++i) EXPECT_EQ(tri[i * lanes + k], frames[k][i]) << lanes << " " << k << " " << i;
        EXPECT_EQ(nx[k], frames[k][9]);
        EXPECT_EQ(ny[k], frames[k][10]);
        EXPECT_EQ(nz[k], frames[k][11]);
      }
    }
  }
}

TEST(RayLanes, WritesHitsAndMissesAsTheCastReturnsThem) {
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> unit(-1.5, 1.5);
  constexpr unsigned kMiss = ~0u;
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  for (int trial = 0; trial < 50; ++trial) {
    const std::size_t lanes = 16, n = trial % 17;   // every count of a last, partial packet
    std::vector<unsigned> g(lanes), p(lanes);
    std::vector<double> t(lanes), b1(lanes), b2(lanes), dn(lanes);
    for (std::size_t k = 0; k < lanes; ++k) {
      const bool hit = rng() % 3 != 0;
      g[k] = hit ? static_cast<unsigned>(rng() % 4) : kMiss;
      p[k] = static_cast<unsigned>(rng() % 100000);   // a miss's: whatever Embree left
      t[k] = 100.0 * std::abs(unit(rng)), b1[k] = unit(rng), b2[k] = unit(rng);
      // d . n beyond 1 by round-off, negative zero and NaN (a degenerate triangle's) among them
      const double choices[] = {unit(rng), -0.0, 1.0 + 1e-15, -1.0 - 1e-15, nan};
      dn[k] = choices[rng() % 5];
    }
    const rtsceres::detail::LaneResults in{g.data(), p.data(), t.data(), b1.data(), b2.data(), dn.data()};
    std::vector<std::vector<unsigned char>> bytes;
    for (const LaneKernels* kernels : {&generic(), &selected()}) {
      std::vector<double> distance(lanes, -7.0), bary(2 * lanes, -7.0), cosine(lanes, -7.0);
      std::vector<std::int32_t> geometry(lanes, -7), primitive(lanes, -7);
      kernels->write_hits(in, n, {distance.data(), geometry.data(), primitive.data(), bary.data(), cosine.data()});
      for (std::size_t k = 0; k < lanes; ++k) {
        if (k >= n) {   // nothing beyond the n asked for
          EXPECT_EQ(distance[k], -7.0);
          EXPECT_EQ(geometry[k], -7);
          EXPECT_EQ(cosine[k], -7.0);
          continue;
        }
        const bool hit = g[k] != kMiss;
        EXPECT_EQ(distance[k], hit ? t[k] : inf) << trial << " " << k;
        EXPECT_EQ(geometry[k], hit ? static_cast<std::int32_t>(g[k]) : -1);
        EXPECT_EQ(primitive[k], hit ? static_cast<std::int32_t>(p[k]) : -1);
        EXPECT_EQ(bary[2 * k], hit ? b1[k] : 0.0);
        EXPECT_EQ(bary[2 * k + 1], hit ? b2[k] : 0.0);
        const double c = std::isnan(dn[k]) ? 1.0 : std::min(1.0, std::abs(dn[k]));
        EXPECT_EQ(cosine[k], hit ? c : 0.0) << trial << " " << k << " dn " << dn[k];
        EXPECT_FALSE(std::signbit(cosine[k])) << "a cosine of -0";
      }
      std::vector<unsigned char> all;
      for (const auto* v : {&distance, &bary, &cosine})
        all.insert(all.end(), reinterpret_cast<const unsigned char*>(v->data()),
                   reinterpret_cast<const unsigned char*>(v->data() + v->size()));
      bytes.push_back(all);
    }
    EXPECT_EQ(bytes[0], bytes[1]) << "the variants differ in a bit, trial " << trial;
  }
}

}  // namespace
