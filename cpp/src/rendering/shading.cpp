// One pass over the caster's hit buffers: texture lookup, albedo and lighting per pixel, added into
// the caller's image. Each formula repeats the numpy reference's operations in its order (clip, floor,
// the two linear blends; E's terms summed in the same order), so both agree to round-off.
#include "rtsceres/rendering/shading.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "rendering/ray_lanes.hpp"

namespace rtsceres {
namespace {

double clip(double x, double lo, double hi) { return std::min(std::max(x, lo), hi); }

// The square's value, exact at every sample (textures.py `Checkerboard.lookup`).
double checker(const SurfaceShading& s, double u, double v) {
  double j = std::floor(clip(u, 0.0, 1.0) * static_cast<double>(s.columns));
  double i = std::floor(clip(v, 0.0, 1.0) * static_cast<double>(s.rows));
  j = std::min(j, static_cast<double>(s.columns - 1));
  i = std::min(i, static_cast<double>(s.rows - 1));
  return std::fmod(i + j, 2.0) == 0.0 ? s.dark : s.light;
}

double irradiance(const LightingTerms& l, const HitBuffers& hits, std::size_t p) {
  double e = l.ambient;
  if (l.sun > 0.0) {
    const double* n = hits.normal + 3 * p;
    const double dot = n[0] * l.sun_direction[0] + n[1] * l.sun_direction[1] + n[2] * l.sun_direction[2];
    e += l.sun * std::max(dot, 0.0);
  }
  if (l.headlight > 0.0) {
    double head = l.headlight * hits.cosine[p];
    if (l.headlight_distance > 0.0) {
      const double q = l.headlight_distance / hits.distance[p];
      head *= q * q;
    }
    e += head;
  }
  return e;
}

void check_buffers(const std::vector<SurfaceShading>& surfaces, const LightingTerms* lighting,
                   const HitBuffers& hits) {
  if (hits.hit == nullptr) throw std::invalid_argument("accumulate_grey: no hit buffer");
  for (const SurfaceShading& s : surfaces) {
    if (s.kind != SurfaceShading::Kind::uniform && hits.texture == nullptr)
      throw std::invalid_argument("accumulate_grey: a textured surface needs the texture coordinates");
    if (s.kind == SurfaceShading::Kind::image && (s.texels == nullptr || s.texture_width < 1 || s.texture_height < 1))
      throw std::invalid_argument("accumulate_grey: an image texture needs at least one texel");
    if (s.kind == SurfaceShading::Kind::checker && (s.columns < 1 || s.rows < 1))
      throw std::invalid_argument("accumulate_grey: a checkerboard needs at least one column and row");
  }
  if (lighting == nullptr) return;
  if (lighting->sun > 0.0 && hits.normal == nullptr)
    throw std::invalid_argument("accumulate_grey: the sun needs the surface normals");
  if (lighting->headlight > 0.0 && (hits.cosine == nullptr || (lighting->headlight_distance > 0.0 &&
                                                               hits.distance == nullptr)))
    throw std::invalid_argument("accumulate_grey: the headlight needs the cosines (and distances for its falloff)");
}

}  // namespace

namespace {

// One pixel's write: added to the sum or (First: the first sample) 0 + value, and (Last: the last
// sample) the sum times `scale` clipped to [0, 1], as render_grey finishes its image.
template <bool First, bool Last>
inline void store(double* accumulated, std::size_t p, double value, double scale) {
  const double start = 0.0;
  const double sum = (First ? start : accumulated[p]) + value;
  accumulated[p] = Last ? std::min(std::max(sum * scale, 0.0), 1.0) : sum;
}

// accumulated[p] (+)= value(p) x E(p) for p in [begin, end), one surface's run of pixels: the
// kind of texture and the lighting chosen once per run, not per pixel.
template <bool First, bool Last, class Value>
void shade_run(const LightingTerms* lighting, const HitBuffers& hits, std::size_t begin, std::size_t end,
               double* accumulated, double scale, Value value) {
  if (lighting == nullptr) {
    for (std::size_t p = begin; p < end; ++p) store<First, Last>(accumulated, p, value(p), scale);
    return;
  }
  for (std::size_t p = begin; p < end; ++p) {
    double v = value(p);
    v *= irradiance(*lighting, hits, p);
    store<First, Last>(accumulated, p, v, scale);
  }
}

template <bool First, bool Last>
void shade(const std::vector<SurfaceShading>& surfaces, double background, const LightingTerms* lighting,
           const HitBuffers& hits, std::size_t n, double* accumulated, double scale) {
  check_buffers(surfaces, lighting, hits);
  const detail::LaneKernels& kernels = detail::selected_lane_kernels();
  const std::int64_t count = static_cast<std::int64_t>(surfaces.size());
  for (std::size_t p = 0; p < n;) {
    const std::int32_t i = hits.hit[p];
    std::size_t end = p + 1;   // the run of pixels on surface i, four at a time then one by one
    const std::int32_t* h = hits.hit;
    while (end + 4 <= n && ((h[end] == i) & (h[end + 1] == i) & (h[end + 2] == i) & (h[end + 3] == i))) end += 4;
    while (end < n && h[end] == i) ++end;
    if (i < 0) {
      for (; p < end; ++p) store<First, Last>(accumulated, p, background, scale);   // the background is not lit
      continue;
    }
    if (i >= count)
      throw std::invalid_argument("accumulate_grey: hit index " + std::to_string(i) + " of " +
                                  std::to_string(count) + " surfaces");
    const SurfaceShading& s = surfaces[static_cast<std::size_t>(i)];
    const double* st = hits.texture;
    const double albedo = s.albedo;
    if (s.kind == SurfaceShading::Kind::image) {
      // The texture's values by the lane kernel (bilinear, all the run's pixels at once), in chunks.
      const detail::TextureLookup texture{s.texels, s.texture_width, s.texture_height};
      constexpr std::size_t kChunk = 64;
      double values[kChunk];
      for (std::size_t c = p; c < end; c += kChunk) {
        const std::size_t m = std::min(kChunk, end - c);
        kernels.bilinear(texture, st + 2 * c, m, values);
        shade_run<First, Last>(lighting, hits, c, c + m, accumulated, scale,
                               [&](std::size_t q) { return albedo * values[q - c]; });
      }
    } else if (s.kind == SurfaceShading::Kind::checker) {
      shade_run<First, Last>(lighting, hits, p, end, accumulated, scale,
                             [&](std::size_t q) { return albedo * checker(s, st[2 * q], st[2 * q + 1]); });
    } else {
      shade_run<First, Last>(lighting, hits, p, end, accumulated, scale, [albedo](std::size_t) { return albedo; });
    }
    p = end;
  }
}

}  // namespace

void accumulate_grey(const std::vector<SurfaceShading>& surfaces, double background, const LightingTerms* lighting,
                     const HitBuffers& hits, std::size_t n, double* accumulated) {
  shade<false, false>(surfaces, background, lighting, hits, n, accumulated, 1.0);
}

void shade_grey(const std::vector<SurfaceShading>& surfaces, double background, const LightingTerms* lighting,
                const HitBuffers& hits, std::size_t n, double* accumulated, bool first, bool last, double scale) {
  if (first && last)
    shade<true, true>(surfaces, background, lighting, hits, n, accumulated, scale);
  else if (first)
    shade<true, false>(surfaces, background, lighting, hits, n, accumulated, scale);
  else if (last)
    shade<false, true>(surfaces, background, lighting, hits, n, accumulated, scale);
  else
    shade<false, false>(surfaces, background, lighting, hits, n, accumulated, scale);
}

}  // namespace rtsceres
