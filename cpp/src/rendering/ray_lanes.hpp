// The per-lane work of a ray packet in double precision, one array per component (structure of
// arrays): checking and normalising the rays before Embree traverses them, and refining the hits
// it found. The inner loops of every exact cast (cast_rays, cast_pixel_rays, the pixel centres of
// render_grey). Types shared by the instruction-set variants (ray_lanes_{generic,avx2}.cpp) and
// their choice (ray_lanes.cpp). Internal to the library.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>

namespace rtsceres::detail {

/// The inputs of the refinement of `lanes` rays and the triangles Embree found for them, one
/// array per component: ray origin o and unit direction d; the triangle's first vertex v0 and
/// edges e1 = v1 - v0, e2 = v2 - v0; Embree's single-precision distance and barycentrics (t, u, v).
struct LaneInputs {
  const double *ox, *oy, *oz, *dx, *dy, *dz;
  const double *v0x, *v0y, *v0z, *e1x, *e1y, *e1z, *e2x, *e2y, *e2z;
  const float *t, *u, *v;
};

/// What a cast writes for each ray (RayHitBuffers' first five arrays): distance, geometry and
/// primitive ids, the barycentrics (b1, b2) interleaved and the cosine of incidence.
struct HitOutputs {
  double* distance;
  std::int32_t* geometry;
  std::int32_t* primitive;
  double* barycentric;
  double* cosine;
};

/// The refined hits of `lanes` rays as the caster writes them out: Embree's geometry and primitive
/// ids (RTC_INVALID_GEOMETRY_ID, all bits set, for a miss), the refined distance and barycentrics
/// and d . n (ray_packets.hpp's LaneHits).
struct LaneResults {
  const unsigned *geometry, *primitive;
  const double *t, *b1, *b2, *dn;
};

/// The view rays of a camera without lens distortion through a tile of pixels, lanes in rows of
/// four (lane k: column k % 4, row k / 4), by PinholeRays::direction's operations on terms
/// computed once per band: with u, v the pixel's coordinates, yn = (v - cv) / fv,
/// xn = ((u - cu) - skew yn) / fu, d = (xn r0 + yn r1) + r2, component by component.
struct PinholeTile {
  const double* columns;   // 4 doubles: u - cu of the tile's four columns
  const double* rows;      // 4 doubles per row of lanes: skew yn, and yn r1 (x, y, z)
  double inv_fu;
  double r0[3], r2[3];
};

/// Where write_tile puts a packet's hits, its lanes rows of four consecutive pixels: row r at
/// band_hit + r band_stride, and at hit, distance, depth + r stride (each may be null: not written).
struct TileOutputs {
  std::int32_t* band_hit;
  std::size_t band_stride;
  std::int32_t* hit;
  double* distance;
  double* depth;
  std::size_t stride;
};

/// An image texture as the grey shading samples it: row-major height x width texels.
struct TextureLookup {
  const double* texels;
  std::int64_t width, height;
};

/// The most lanes a kernel takes at once: the widest packet (AVX-512's 16 rays).
constexpr std::size_t kMaxLanes = 16;

/// The lane kernels of one instruction set. `lanes` is a multiple of 4, at most kMaxLanes. `rays` holds
/// `lanes` rays as six consecutive arrays of `lanes` doubles: ox, oy, oz, dx, dy, dz.
struct LaneKernels {
  /// Whether every ray is finite with a non-zero direction.
  bool (*valid)(const double* rays, std::size_t lanes);
  /// Scales the directions (rays + 3 lanes ..) to unit length, d * (1 / sqrt(dx^2 + dy^2 + dz^2))
  /// summed in this order, and writes the factors 1 / |d| to `inverse_lengths` unless it is null;
  /// returns false (and changes nothing) if a squared length leaves the double range, for which
  /// the caller scales first.
  bool (*normalise)(double* rays, std::size_t lanes, double* inverse_lengths);
  /// n doubles rounded to single precision (the rays Embree traverses).
  void (*to_float)(const double* in, std::size_t n, float* out);
  /// Moller-Trumbore in double precision for each lane: with p = d x e2, det = p . e1,
  /// s = o - v0, q = s x e1: t = max(0, (q . e2) / det), b1 = (p . s) / det, b2 = (q . d) / det,
  /// or Embree's (t, u, v) for a ray grazing the plane (det^2 <= 1e-28 |e1|^2 |e2|^2:
  /// |det| <= 1e-14 |e1| |e2|, no square roots).
  void (*refine)(const LaneInputs& in, std::size_t lanes, double* t, double* b1, double* b2);
  /// `lanes` rays given as rows (x, y, z) of `origins` and `directions` into the six lane arrays
  /// of `rays` (the layout above).
  void (*transpose_rays)(const double* origins, const double* directions, std::size_t lanes, double* rays);
  /// Each lane's triangle frame (12 doubles: v0, e1, e2, unit normal; SceneGeometry's
  /// TriangleFrames) into nine lane arrays of `lanes` doubles (v0x .. e2z) at `triangles` and three
  /// at nx, ny, nz.
  void (*gather_frames)(const double* const* frames, std::size_t lanes, double* triangles, double* nx, double* ny,
                        double* nz);
  /// The first n (<= lanes) results written out: a hit's distance t, ids, (b1, b2) and cosine
  /// min(1, |d . n|); a miss's +inf, -1, -1, (0, 0) and 0.
  void (*write_hits)(const LaneResults& in, std::size_t n, const HitOutputs& out);
  /// The rays of `tile` (PinholeTile) into the three direction arrays of `lanes` doubles at
  /// `directions` (dx, dy, dz), normalised as `normalise` does, their 1 / |d| to
  /// `inverse_lengths` and the unit directions in single precision to the three consecutive
  /// arrays of `lanes` floats at `floats` (Embree's dir_x, dir_y, dir_z). Returns false if a
  /// squared length leaves the double range: the directions are then written unnormalised, and
  /// neither the factors nor the floats.
  bool (*pinhole_rays)(const PinholeTile& tile, std::size_t lanes, double* directions, double* inverse_lengths,
                       float* floats);
  /// `refine` for `lanes` rays (`rays`: the six lane arrays) that all hit the one triangle
  /// `frame` (12 doubles, SceneGeometry's TriangleFrames): the same operations, so the same bits,
  /// as `refine` on the frame gathered into every lane.
  void (*refine_one)(const double* rays, const double* frame, const float* tfar, const float* u, const float* v,
                     std::size_t lanes, double* t, double* b1, double* b2);
  /// A packet's hits (geometry ids, RTC_INVALID_GEOMETRY_ID for a miss; distances t; axial
  /// cosines) written out (TileOutputs): the geometry id as a signed surface index (a miss's all
  /// bits set: -1) to band_hit and hit, t (+inf for a miss) to distance, t x axial (+inf for a
  /// miss) to depth.
  void (*write_tile)(const unsigned* geometry, const double* t, const double* axial, std::size_t lanes,
                     const TileOutputs& out);
  /// values[j] for j < n: the texture bilinear between texel centres, clamped at the border
  /// (textures.py `_bilinear`), at (s, t) = (st[2j], st[2j + 1]): with x = clip(s w - 0.5, 0,
  /// w - 1), x0 = min(floor(x), max(w - 2, 0)), x1 = min(x0 + 1, w - 1), fx = x - x0 (y alike),
  /// (row y0 at x0 (1 - fx) + at x1 fx) (1 - fy) + (row y1 alike) fy; NaN for a NaN coordinate.
  void (*bilinear)(const TextureLookup& texture, const double* st, std::size_t n, double* values);
  /// The texture coordinates of `lanes` hits on one triangle whose vertices have the texture
  /// coordinates uv = (s0, t0, s1, t1, s2, t2), at barycentric (b1, b2): ((1 - b1) - b2) s0 +
  /// b1 s1 + b2 s2 summed left to right (and t alike), as (s, t) pairs, the lanes' rows of four at
  /// texture + r stride.
  void (*texture_one)(const double* b1, const double* b2, const double* uv, std::size_t lanes, double* texture,
                      std::size_t stride);
  /// A packet's rays made ready in one pass: `lanes` rows (x, y, z) of `origins` and `directions`
  /// transposed into `rays` (transpose_rays), checked (valid), the directions normalised
  /// (normalise, no factors) and the six lane arrays rounded to single precision (to_float) into
  /// the three consecutive arrays of `lanes` floats at `origin_floats` and at `direction_floats`
  /// (Embree's org_x .. org_z and dir_x .. dir_z): the same bits as those kernels one after
  /// another. Returns false if a ray is not valid or a squared length leaves the double range;
  /// `rays` and the floats are then unspecified, and the caller takes those kernels one by one.
  bool (*prepare_rays)(const double* origins, const double* directions, std::size_t lanes, double* rays,
                       float* origin_floats, float* direction_floats);
};
// Every variant does the same operations in the same order, without fused multiply-adds, so all
// give the same bits.

namespace {   // internal linkage: the AVX2 variant's copy is compiled for AVX2 alone

// bilinear for one pixel (floor of a coordinate clipped to >= 0 is its truncation).
inline double bilinear_one(const TextureLookup& tex, double u, double v) {
  const std::int64_t w = tex.width, h = tex.height;
  const double wd = static_cast<double>(w), hd = static_cast<double>(h);
  double x = u * wd - 0.5, y = v * hd - 0.5;
  if (!(x == x && y == y)) return x + y;   // NaN
  x = std::min(std::max(x, 0.0), wd - 1.0);
  y = std::min(std::max(y, 0.0), hd - 1.0);
  const std::int64_t x0 = std::min(static_cast<std::int64_t>(x), std::max<std::int64_t>(w - 2, 0));
  const std::int64_t y0 = std::min(static_cast<std::int64_t>(y), std::max<std::int64_t>(h - 2, 0));
  const std::int64_t x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  const double fx = x - static_cast<double>(x0), fy = y - static_cast<double>(y0);
  const double* r0 = tex.texels + y0 * w;
  const double* r1 = tex.texels + y1 * w;
  const double top = r0[x0] * (1.0 - fx) + r0[x1] * fx;
  const double bottom = r1[x0] * (1.0 - fx) + r1[x1] * fx;
  return top * (1.0 - fy) + bottom * fy;
}

}  // namespace

extern const LaneKernels kGenericLaneKernels;
#if defined(RTSCERES_X86_KERNELS)
/// The AVX2 kernels (ray_lanes_avx2.cpp), for CPUs that run AVX2 only.
const LaneKernels& avx2_lane_kernels();
#endif

/// The variant for this CPU (AVX2 where it runs, else generic), chosen once.
const LaneKernels& selected_lane_kernels();

}  // namespace rtsceres::detail
