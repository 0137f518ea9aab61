// The lane kernels of a ray packet, four lanes at a time (AVX2): the operations of the generic
// variant in the same order, each on four doubles, no fused multiply-adds, so the bits are the
// same (ray_lanes.hpp). Compiled with -mavx2 and called only on CPUs that run it; it defines
// nothing with external linkage but its entry point, avx2_lane_kernels.
#include <immintrin.h>

#include <algorithm>
#include <cstdint>

#include "rendering/ray_lanes.hpp"

namespace rtsceres::detail {
namespace {

inline __m256d mul(__m256d a, __m256d b) { return _mm256_mul_pd(a, b); }
inline __m256d sub(__m256d a, __m256d b) { return _mm256_sub_pd(a, b); }
// a . b = ax bx + ay by + az bz, summed left to right as the generic variant does.
inline __m256d dot(__m256d ax, __m256d ay, __m256d az, __m256d bx, __m256d by, __m256d bz) {
  return _mm256_add_pd(_mm256_add_pd(mul(ax, bx), mul(ay, by)), mul(az, bz));
}

bool valid(const double* rays, std::size_t lanes) {
  const __m256d zero = _mm256_setzero_pd();
  __m256d bad = zero;
  for (std::size_t k = 0; k < lanes; k += 4) {
    // x - x is 0 exactly for a finite x, NaN for an infinite or NaN one (unordered: "not equal").
    for (int c = 0; c < 6; ++c) {
      const __m256d x = _mm256_loadu_pd(rays + c * lanes + k);
      bad = _mm256_or_pd(bad, _mm256_cmp_pd(sub(x, x), zero, _CMP_NEQ_UQ));
    }
    const __m256d dx = _mm256_loadu_pd(rays + 3 * lanes + k), dy = _mm256_loadu_pd(rays + 4 * lanes + k),
                  dz = _mm256_loadu_pd(rays + 5 * lanes + k);
    const __m256d null = _mm256_and_pd(_mm256_and_pd(_mm256_cmp_pd(dx, zero, _CMP_EQ_OQ),
                                                     _mm256_cmp_pd(dy, zero, _CMP_EQ_OQ)),
                                       _mm256_cmp_pd(dz, zero, _CMP_EQ_OQ));
    bad = _mm256_or_pd(bad, null);
  }
  return _mm256_movemask_pd(bad) == 0;
}

bool normalise(double* rays, std::size_t lanes, double* inverse_lengths) {
  double* dx = rays + 3 * lanes;
  double* dy = dx + lanes;
  double* dz = dy + lanes;
  const __m256d one = _mm256_set1_pd(1.0), zero = _mm256_setzero_pd(), inf = _mm256_set1_pd(__builtin_inf());
  __m256d inv[kMaxLanes / 4];
  __m256d ok = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
  for (std::size_t k = 0; k < lanes; k += 4) {
    const __m256d x = _mm256_loadu_pd(dx + k), y = _mm256_loadu_pd(dy + k), z = _mm256_loadu_pd(dz + k);
    const __m256d i = _mm256_div_pd(one, _mm256_sqrt_pd(dot(x, y, z, x, y, z)));
    ok = _mm256_and_pd(ok, _mm256_and_pd(_mm256_cmp_pd(i, zero, _CMP_GT_OQ), _mm256_cmp_pd(i, inf, _CMP_LT_OQ)));
    inv[k / 4] = i;
  }
  if (_mm256_movemask_pd(ok) != 0xF) return false;
  for (std::size_t k = 0; k < lanes; k += 4) {
    _mm256_storeu_pd(dx + k, mul(_mm256_loadu_pd(dx + k), inv[k / 4]));
    _mm256_storeu_pd(dy + k, mul(_mm256_loadu_pd(dy + k), inv[k / 4]));
    _mm256_storeu_pd(dz + k, mul(_mm256_loadu_pd(dz + k), inv[k / 4]));
    if (inverse_lengths) _mm256_storeu_pd(inverse_lengths + k, inv[k / 4]);
  }
  return true;
}

void to_float(const double* in, std::size_t n, float* out) {
  std::size_t i = 0;
  for (; i + 4 <= n; i += 4) _mm_storeu_ps(out + i, _mm256_cvtpd_ps(_mm256_loadu_pd(in + i)));
  for (; i < n; ++i) out[i] = static_cast<float>(in[i]);
}

// Moller-Trumbore of four rays (directions dx, dy, dz; s = origin - v0) on four triangles (edges
// e1, e2; `bound` = 1e-28 |e1|^2 |e2|^2, the grazing limit), the hit written at t, b1, b2, or
// Embree's (tfar, u, v) for a ray grazing its triangle's plane. refine and refine_one share it:
// the same operations in the same order, so the same bits.
struct Lanes3 {
  __m256d x, y, z;
};
inline void moller_trumbore4(const Lanes3& d, const Lanes3& s, const Lanes3& e1, const Lanes3& e2, __m256d bound,
                             const float* tfar, const float* u, const float* v, double* t, double* b1, double* b2) {
  const __m256d one = _mm256_set1_pd(1.0), zero = _mm256_setzero_pd();
  const __m256d px = sub(mul(d.y, e2.z), mul(d.z, e2.y)), py = sub(mul(d.z, e2.x), mul(d.x, e2.z)),
                pz = sub(mul(d.x, e2.y), mul(d.y, e2.x));
  const __m256d det = dot(px, py, pz, e1.x, e1.y, e1.z);
  const __m256d steep = _mm256_cmp_pd(mul(det, det), bound, _CMP_GT_OQ);   // not grazing
  const __m256d qx = sub(mul(s.y, e1.z), mul(s.z, e1.y)), qy = sub(mul(s.z, e1.x), mul(s.x, e1.z)),
                qz = sub(mul(s.x, e1.y), mul(s.y, e1.x));
  const __m256d inv_det = _mm256_div_pd(one, _mm256_blendv_pd(one, det, steep));
  // max(along, 0) is along > 0 ? along : 0, as the generic variant's (0 for NaN).
  const __m256d along = _mm256_max_pd(mul(dot(qx, qy, qz, e2.x, e2.y, e2.z), inv_det), zero);
  const __m256d u1 = mul(dot(px, py, pz, s.x, s.y, s.z), inv_det);
  const __m256d u2 = mul(dot(qx, qy, qz, d.x, d.y, d.z), inv_det);
  const __m256d tf = _mm256_cvtps_pd(_mm_loadu_ps(tfar)), uf = _mm256_cvtps_pd(_mm_loadu_ps(u)),
                vf = _mm256_cvtps_pd(_mm_loadu_ps(v));
  _mm256_storeu_pd(t, _mm256_blendv_pd(tf, along, steep));
  _mm256_storeu_pd(b1, _mm256_blendv_pd(uf, u1, steep));
  _mm256_storeu_pd(b2, _mm256_blendv_pd(vf, u2, steep));
}

// 1e-28 |e1|^2 |e2|^2: below it det^2 counts as grazing (|det| <= 1e-14 |e1| |e2|).
inline __m256d grazing_bound(const Lanes3& e1, const Lanes3& e2) {
  return mul(mul(_mm256_set1_pd(1e-28), dot(e1.x, e1.y, e1.z, e1.x, e1.y, e1.z)), dot(e2.x, e2.y, e2.z, e2.x, e2.y, e2.z));
}

void refine(const LaneInputs& in, std::size_t lanes, double* t, double* b1, double* b2) {
  for (std::size_t k = 0; k < lanes; k += 4) {
    const Lanes3 d{_mm256_loadu_pd(in.dx + k), _mm256_loadu_pd(in.dy + k), _mm256_loadu_pd(in.dz + k)};
    const Lanes3 e1{_mm256_loadu_pd(in.e1x + k), _mm256_loadu_pd(in.e1y + k), _mm256_loadu_pd(in.e1z + k)};
    const Lanes3 e2{_mm256_loadu_pd(in.e2x + k), _mm256_loadu_pd(in.e2y + k), _mm256_loadu_pd(in.e2z + k)};
    const Lanes3 s{sub(_mm256_loadu_pd(in.ox + k), _mm256_loadu_pd(in.v0x + k)),
                   sub(_mm256_loadu_pd(in.oy + k), _mm256_loadu_pd(in.v0y + k)),
                   sub(_mm256_loadu_pd(in.oz + k), _mm256_loadu_pd(in.v0z + k))};
    moller_trumbore4(d, s, e1, e2, grazing_bound(e1, e2), in.t + k, in.u + k, in.v + k, t + k, b1 + k, b2 + k);
  }
}

// Rows (x, y, z) of four rays, 12 consecutive doubles, into the lane arrays x, y, z: the three
// loads regrouped by halves so that each half holds two rays, then blended and shuffled.
inline Lanes3 rows_as_lanes(const double* rows) {
  const __m256d m0 = _mm256_loadu_pd(rows), m1 = _mm256_loadu_pd(rows + 4), m2 = _mm256_loadu_pd(rows + 8);
  // m0 = x0 y0 z0 x1, m1 = y1 z1 x2 y2, m2 = z2 x3 y3 z3
  const __m256d a = _mm256_permute2f128_pd(m0, m1, 0x30);   // x0 y0 | x2 y2
  const __m256d b = _mm256_permute2f128_pd(m0, m2, 0x21);   // z0 x1 | z2 x3
  const __m256d c = _mm256_permute2f128_pd(m1, m2, 0x30);   // y1 z1 | y3 z3
  return {_mm256_blend_pd(a, b, 0b1010), _mm256_shuffle_pd(a, c, 0b0101), _mm256_blend_pd(b, c, 0b1010)};
}
inline void transpose_rows(const double* rows, double* x, double* y, double* z) {
  const Lanes3 l = rows_as_lanes(rows);
  _mm256_storeu_pd(x, l.x);
  _mm256_storeu_pd(y, l.y);
  _mm256_storeu_pd(z, l.z);
}

void transpose_rays(const double* origins, const double* directions, std::size_t lanes, double* rays) {
  for (std::size_t k = 0; k < lanes; k += 4) {
    transpose_rows(origins + 3 * k, rays + k, rays + lanes + k, rays + 2 * lanes + k);
    transpose_rows(directions + 3 * k, rays + 3 * lanes + k, rays + 4 * lanes + k, rays + 5 * lanes + k);
  }
}

// Four rows a0..a3 of four doubles as four columns: out_i[k] = a_k[i].
inline void transpose4(__m256d a0, __m256d a1, __m256d a2, __m256d a3, double* o0, double* o1, double* o2,
                       double* o3) {
  const __m256d t0 = _mm256_unpacklo_pd(a0, a1), t1 = _mm256_unpackhi_pd(a0, a1);
  const __m256d t2 = _mm256_unpacklo_pd(a2, a3), t3 = _mm256_unpackhi_pd(a2, a3);
  _mm256_storeu_pd(o0, _mm256_permute2f128_pd(t0, t2, 0x20));
  _mm256_storeu_pd(o1, _mm256_permute2f128_pd(t1, t3, 0x20));
  _mm256_storeu_pd(o2, _mm256_permute2f128_pd(t0, t2, 0x31));
  _mm256_storeu_pd(o3, _mm256_permute2f128_pd(t1, t3, 0x31));
}

void gather_frames(const double* const* frames, std::size_t lanes, double* triangles, double* nx, double* ny,
                   double* nz) {
  for (std::size_t k = 0; k < lanes; k += 4) {
    const double *f0 = frames[k], *f1 = frames[k + 1], *f2 = frames[k + 2], *f3 = frames[k + 3];
    double* row[12];
    for (std::size_t i = 0; i < 9; ++i) row[i] = triangles + i * lanes + k;
    row[9] = nx + k, row[10] = ny + k, row[11] = nz + k;
    for (int c = 0; c < 12; c += 4)
      transpose4(_mm256_loadu_pd(f0 + c), _mm256_loadu_pd(f1 + c), _mm256_loadu_pd(f2 + c), _mm256_loadu_pd(f3 + c),
                 row[c], row[c + 1], row[c + 2], row[c + 3]);
  }
}

void write_hits(const LaneResults& in, std::size_t n, const HitOutputs& out) {
  const __m128i all = _mm_set1_epi32(-1);
  const __m256d inf = _mm256_set1_pd(__builtin_inf()), one = _mm256_set1_pd(1.0), sign = _mm256_set1_pd(-0.0);
  std::size_t k = 0;
  for (; k + 4 <= n; k += 4) {
    const __m128i g = _mm_loadu_si128(reinterpret_cast<const __m128i*>(in.geometry + k));
    const __m128i p = _mm_loadu_si128(reinterpret_cast<const __m128i*>(in.primitive + k));
    const __m128i miss = _mm_cmpeq_epi32(g, all);   // all bits set: RTC_INVALID_GEOMETRY_ID
    const __m256d miss64 = _mm256_castsi256_pd(_mm256_cvtepi32_epi64(miss));
    // A miss's ids are -1: all bits set, which or-ing the mask gives.
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out.geometry + k), _mm_or_si128(g, miss));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out.primitive + k), _mm_or_si128(p, miss));
    _mm256_storeu_pd(out.distance + k, _mm256_blendv_pd(_mm256_loadu_pd(in.t + k), inf, miss64));
    const __m256d b1 = _mm256_andnot_pd(miss64, _mm256_loadu_pd(in.b1 + k));
    const __m256d b2 = _mm256_andnot_pd(miss64, _mm256_loadu_pd(in.b2 + k));
    const __m256d lo = _mm256_unpacklo_pd(b1, b2), hi = _mm256_unpackhi_pd(b1, b2);   // b1 b2 of rays 0, 2 | 1, 3
    _mm256_storeu_pd(out.barycentric + 2 * k, _mm256_permute2f128_pd(lo, hi, 0x20));
    _mm256_storeu_pd(out.barycentric + 2 * k + 4, _mm256_permute2f128_pd(lo, hi, 0x31));
    // min(|dn|, 1) is |dn| < 1 ? |dn| : 1, std::min(1.0, |dn|)'s choice (1 for NaN).
    const __m256d cosine = _mm256_min_pd(_mm256_andnot_pd(sign, _mm256_loadu_pd(in.dn + k)), one);
    _mm256_storeu_pd(out.cosine + k, _mm256_andnot_pd(miss64, cosine));
  }
  for (; k < n; ++k) {
    const bool hit = in.geometry[k] != ~0u;
    const double dn = __builtin_fabs(in.dn[k]);
    out.distance[k] = hit ? in.t[k] : __builtin_inf();
    out.geometry[k] = hit ? static_cast<std::int32_t>(in.geometry[k]) : -1;
    out.primitive[k] = hit ? static_cast<std::int32_t>(in.primitive[k]) : -1;
    out.barycentric[2 * k] = hit ? in.b1[k] : 0.0;
    out.barycentric[2 * k + 1] = hit ? in.b2[k] : 0.0;
    out.cosine[k] = hit ? (dn < 1.0 ? dn : 1.0) : 0.0;
  }
}

bool pinhole_rays(const PinholeTile& tile, std::size_t lanes, double* directions, double* inverse_lengths,
                  float* floats) {
  double* dx = directions;
  double* dy = dx + lanes;
  double* dz = dy + lanes;
  const __m256d columns = _mm256_loadu_pd(tile.columns), inv_fu = _mm256_set1_pd(tile.inv_fu);
  const __m256d r0x = _mm256_set1_pd(tile.r0[0]), r0y = _mm256_set1_pd(tile.r0[1]), r0z = _mm256_set1_pd(tile.r0[2]);
  const __m256d r2x = _mm256_set1_pd(tile.r2[0]), r2y = _mm256_set1_pd(tile.r2[1]), r2z = _mm256_set1_pd(tile.r2[2]);
  const __m256d one = _mm256_set1_pd(1.0), zero = _mm256_setzero_pd(), inf = _mm256_set1_pd(__builtin_inf());
  __m256d x[kMaxLanes / 4], y[kMaxLanes / 4], z[kMaxLanes / 4], inv[kMaxLanes / 4];
  __m256d ok = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
  for (std::size_t k = 0; k < lanes; k += 4) {
    const double* row = tile.rows + k;   // 4 doubles per row of four lanes
    const __m256d xn = mul(sub(columns, _mm256_set1_pd(row[0])), inv_fu);
    const std::size_t g = k / 4;
    x[g] = _mm256_add_pd(_mm256_add_pd(mul(xn, r0x), _mm256_set1_pd(row[1])), r2x);
    y[g] = _mm256_add_pd(_mm256_add_pd(mul(xn, r0y), _mm256_set1_pd(row[2])), r2y);
    z[g] = _mm256_add_pd(_mm256_add_pd(mul(xn, r0z), _mm256_set1_pd(row[3])), r2z);
    const __m256d i = _mm256_div_pd(one, _mm256_sqrt_pd(dot(x[g], y[g], z[g], x[g], y[g], z[g])));
    ok = _mm256_and_pd(ok, _mm256_and_pd(_mm256_cmp_pd(i, zero, _CMP_GT_OQ), _mm256_cmp_pd(i, inf, _CMP_LT_OQ)));
    inv[g] = i;
  }
  if (_mm256_movemask_pd(ok) != 0xF) {
    for (std::size_t k = 0; k < lanes; k += 4) {
      _mm256_storeu_pd(dx + k, x[k / 4]);
      _mm256_storeu_pd(dy + k, y[k / 4]);
      _mm256_storeu_pd(dz + k, z[k / 4]);
    }
    return false;
  }
  for (std::size_t k = 0; k < lanes; k += 4) {
    const std::size_t g = k / 4;
    const __m256d ux = mul(x[g], inv[g]), uy = mul(y[g], inv[g]), uz = mul(z[g], inv[g]);
    _mm256_storeu_pd(dx + k, ux);
    _mm256_storeu_pd(dy + k, uy);
    _mm256_storeu_pd(dz + k, uz);
    _mm256_storeu_pd(inverse_lengths + k, inv[g]);
    _mm_storeu_ps(floats + k, _mm256_cvtpd_ps(ux));
    _mm_storeu_ps(floats + lanes + k, _mm256_cvtpd_ps(uy));
    _mm_storeu_ps(floats + 2 * lanes + k, _mm256_cvtpd_ps(uz));
  }
  return true;
}

void refine_one(const double* rays, const double* frame, const float* tfar, const float* u, const float* v,
                std::size_t lanes, double* t, double* b1, double* b2) {
  // refine's operations with the triangle's terms computed once: they are the same in every lane.
  const __m256d v0x = _mm256_set1_pd(frame[0]), v0y = _mm256_set1_pd(frame[1]), v0z = _mm256_set1_pd(frame[2]);
  const Lanes3 e1{_mm256_set1_pd(frame[3]), _mm256_set1_pd(frame[4]), _mm256_set1_pd(frame[5])};
  const Lanes3 e2{_mm256_set1_pd(frame[6]), _mm256_set1_pd(frame[7]), _mm256_set1_pd(frame[8])};
  const __m256d bound = grazing_bound(e1, e2);
  const double *ox = rays, *oy = rays + lanes, *oz = rays + 2 * lanes, *dxs = rays + 3 * lanes,
               *dys = rays + 4 * lanes, *dzs = rays + 5 * lanes;
  for (std::size_t k = 0; k < lanes; k += 4) {
    const Lanes3 d{_mm256_loadu_pd(dxs + k), _mm256_loadu_pd(dys + k), _mm256_loadu_pd(dzs + k)};
    const Lanes3 s{sub(_mm256_loadu_pd(ox + k), v0x), sub(_mm256_loadu_pd(oy + k), v0y), sub(_mm256_loadu_pd(oz + k), v0z)};
    moller_trumbore4(d, s, e1, e2, bound, tfar + k, u + k, v + k, t + k, b1 + k, b2 + k);
  }
}

void write_tile(const unsigned* geometry, const double* t, const double* axial, std::size_t lanes,
                const TileOutputs& out) {
  const __m128i all = _mm_set1_epi32(-1);
  const __m256d inf = _mm256_set1_pd(__builtin_inf());
  for (std::size_t k = 0; k < lanes; k += 4) {
    const std::size_t r = k / 4;
    const __m128i g = _mm_loadu_si128(reinterpret_cast<const __m128i*>(geometry + k));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out.band_hit + r * out.band_stride), g);   // a miss's: -1
    if (out.hit) _mm_storeu_si128(reinterpret_cast<__m128i*>(out.hit + r * out.stride), g);
    const __m256d miss = _mm256_castsi256_pd(_mm256_cvtepi32_epi64(_mm_cmpeq_epi32(g, all)));
    const __m256d d = _mm256_loadu_pd(t + k);
    if (out.distance) _mm256_storeu_pd(out.distance + r * out.stride, _mm256_blendv_pd(d, inf, miss));
    if (out.depth)
      _mm256_storeu_pd(out.depth + r * out.stride, _mm256_blendv_pd(mul(d, _mm256_loadu_pd(axial + k)), inf, miss));
  }
}

void texture_one(const double* b1, const double* b2, const double* uv, std::size_t lanes, double* texture,
                 std::size_t stride) {
  const __m256d one = _mm256_set1_pd(1.0);
  const __m256d s0 = _mm256_set1_pd(uv[0]), t0 = _mm256_set1_pd(uv[1]), s1 = _mm256_set1_pd(uv[2]),
                t1 = _mm256_set1_pd(uv[3]), s2 = _mm256_set1_pd(uv[4]), t2 = _mm256_set1_pd(uv[5]);
  for (std::size_t k = 0; k < lanes; k += 4) {
    const __m256d u = _mm256_loadu_pd(b1 + k), v = _mm256_loadu_pd(b2 + k);
    const __m256d w0 = sub(sub(one, u), v);
    const __m256d s = _mm256_add_pd(_mm256_add_pd(mul(w0, s0), mul(u, s1)), mul(v, s2));
    const __m256d t = _mm256_add_pd(_mm256_add_pd(mul(w0, t0), mul(u, t1)), mul(v, t2));
    const __m256d lo = _mm256_unpacklo_pd(s, t), hi = _mm256_unpackhi_pd(s, t);   // s t of lanes 0, 2 | 1, 3
    double* row = texture + (k / 4) * stride;
    _mm256_storeu_pd(row, _mm256_permute2f128_pd(lo, hi, 0x20));
    _mm256_storeu_pd(row + 4, _mm256_permute2f128_pd(lo, hi, 0x31));
  }
}

void bilinear(const TextureLookup& texture, const double* st, std::size_t n, double* values) {
  const std::int64_t w = texture.width, h = texture.height;
  std::size_t j = 0;
  if (w * h <= (std::int64_t{1} << 31) - 1) {   // texel indices in 32 bits (the gathers')
    const __m256d wd = _mm256_set1_pd(static_cast<double>(w)), hd = _mm256_set1_pd(static_cast<double>(h));
    const __m256d half = _mm256_set1_pd(0.5), zero = _mm256_setzero_pd(), one = _mm256_set1_pd(1.0);
    const __m256d x_max = _mm256_set1_pd(static_cast<double>(w) - 1.0), y_max = _mm256_set1_pd(static_cast<double>(h) - 1.0);
    const __m256d x_last = _mm256_set1_pd(static_cast<double>(std::max<std::int64_t>(w - 2, 0)));
    const __m256d y_last = _mm256_set1_pd(static_cast<double>(std::max<std::int64_t>(h - 2, 0)));
    const __m256d all_lanes = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
    const __m256d w_last = _mm256_set1_pd(static_cast<double>(w - 1)), h_last = _mm256_set1_pd(static_cast<double>(h - 1));
    for (; j + 4 <= n; j += 4) {
      const __m256d a = _mm256_loadu_pd(st + 2 * j), b = _mm256_loadu_pd(st + 2 * j + 4);   // s0 t0 s1 t1 | s2 t2 s3 t3
      const __m256d u = _mm256_permute4x64_pd(_mm256_unpacklo_pd(a, b), 0xD8);
      const __m256d v = _mm256_permute4x64_pd(_mm256_unpackhi_pd(a, b), 0xD8);
      // std::min(std::max(x, 0), hi): max_pd(0, x) is x < 0 ? 0 : x, min_pd(hi, m) is hi < m ? hi : m (NaN kept).
      const __m256d x = _mm256_min_pd(x_max, _mm256_max_pd(zero, sub(mul(u, wd), half)));
      const __m256d y = _mm256_min_pd(y_max, _mm256_max_pd(zero, sub(mul(v, hd), half)));
      // The integers as exact doubles: truncation (floor of x >= 0), then the clamps.
      const __m256d x0 = _mm256_min_pd(x_last, _mm256_round_pd(x, _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC));
      const __m256d y0 = _mm256_min_pd(y_last, _mm256_round_pd(y, _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC));
      const __m256d x1 = _mm256_min_pd(w_last, _mm256_add_pd(x0, one));
      const __m256d y1 = _mm256_min_pd(h_last, _mm256_add_pd(y0, one));
      const __m256d fx = sub(x, x0), fy = sub(y, y0);
      // A NaN coordinate reads texel 0 (its value is NaN through fx or fy).
      const __m256d ordered = _mm256_cmp_pd(_mm256_add_pd(x, y), _mm256_add_pd(x, y), _CMP_ORD_Q);
      const __m256d row0 = mul(y0, wd), row1 = mul(y1, wd);
      const auto index = [&](__m256d row, __m256d col) {
        return _mm256_cvttpd_epi32(_mm256_and_pd(_mm256_add_pd(row, col), ordered));
      };
      // The masked gather with every lane on (the plain one's undefined start trips -Wmaybe-uninitialized).
      const auto gather = [&](__m128i i) { return _mm256_mask_i32gather_pd(zero, texture.texels, i, all_lanes, 8); };
      const __m256d t00 = gather(index(row0, x0)), t01 = gather(index(row0, x1));
      const __m256d t10 = gather(index(row1, x0)), t11 = gather(index(row1, x1));
      const __m256d gx = sub(one, fx), gy = sub(one, fy);
      const __m256d top = _mm256_add_pd(mul(t00, gx), mul(t01, fx));
      const __m256d bottom = _mm256_add_pd(mul(t10, gx), mul(t11, fx));
      _mm256_storeu_pd(values + j, _mm256_add_pd(mul(top, gy), mul(bottom, fy)));
    }
  }
  for (; j < n; ++j) values[j] = bilinear_one(texture, st[2 * j], st[2 * j + 1]);
}

// transpose_rays, valid, normalise and to_float fused: the same operations on the same values,
// the lanes of four rays at a time held in registers instead of stored and loaded between them.
bool prepare_rays(const double* origins, const double* directions, std::size_t lanes, double* rays,
                  float* origin_floats, float* direction_floats) {
  const __m256d zero = _mm256_setzero_pd(), one = _mm256_set1_pd(1.0), inf = _mm256_set1_pd(__builtin_inf());
  __m256d bad = zero;   // valid's test
  __m256d ok = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));   // normalise's
  for (std::size_t k = 0; k < lanes; k += 4) {
    const Lanes3 o = rows_as_lanes(origins + 3 * k), d = rows_as_lanes(directions + 3 * k);
    for (const __m256d x : {o.x, o.y, o.z, d.x, d.y, d.z})
      bad = _mm256_or_pd(bad, _mm256_cmp_pd(sub(x, x), zero, _CMP_NEQ_UQ));
    bad = _mm256_or_pd(bad, _mm256_and_pd(_mm256_and_pd(_mm256_cmp_pd(d.x, zero, _CMP_EQ_OQ),
                                                        _mm256_cmp_pd(d.y, zero, _CMP_EQ_OQ)),
                                          _mm256_cmp_pd(d.z, zero, _CMP_EQ_OQ)));
    const __m256d i = _mm256_div_pd(one, _mm256_sqrt_pd(dot(d.x, d.y, d.z, d.x, d.y, d.z)));
    ok = _mm256_and_pd(ok, _mm256_and_pd(_mm256_cmp_pd(i, zero, _CMP_GT_OQ), _mm256_cmp_pd(i, inf, _CMP_LT_OQ)));
    const __m256d lane[6] = {o.x, o.y, o.z, mul(d.x, i), mul(d.y, i), mul(d.z, i)};
    for (std::size_t c = 0; c < 6; ++c) {
      _mm256_storeu_pd(rays + c * lanes + k, lane[c]);
      float* floats = c < 3 ? origin_floats + c * lanes : direction_floats + (c - 3) * lanes;
      _mm_storeu_ps(floats + k, _mm256_cvtpd_ps(lane[c]));
    }
  }
  return _mm256_movemask_pd(bad) == 0 && _mm256_movemask_pd(ok) == 0xF;
}

}  // namespace

const LaneKernels& avx2_lane_kernels() {
  static const LaneKernels kernels{valid,         normalise,  to_float,     refine,     transpose_rays,
                                   gather_frames, write_hits, pinhole_rays, refine_one, write_tile,
                                   bilinear,      texture_one,  prepare_rays};
  return kernels;
}

}  // namespace rtsceres::detail
