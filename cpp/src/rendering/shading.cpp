// One pass over the caster's hit buffers: texture lookup, albedo and lighting per pixel, added into
// the caller's image. Each formula repeats the numpy reference's operations in its order (clip, floor,
// the two linear blends; E's terms summed in the same order), so both agree to round-off.
#include "rtsceres/rendering/shading.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace rtsceres {
namespace {

double clip(double x, double lo, double hi) { return std::min(std::max(x, lo), hi); }

// Bilinear between texel centres, clamped at the border (textures.py `_bilinear`).
double bilinear(const SurfaceShading& s, double u, double v) {
  const std::int64_t w = s.texture_width, h = s.texture_height;
  const double x = clip(u * static_cast<double>(w) - 0.5, 0.0, static_cast<double>(w) - 1.0);
  const double y = clip(v * static_cast<double>(h) - 0.5, 0.0, static_cast<double>(h) - 1.0);
  const std::int64_t x0 = std::min(static_cast<std::int64_t>(std::floor(x)), std::max<std::int64_t>(w - 2, 0));
  const std::int64_t y0 = std::min(static_cast<std::int64_t>(std::floor(y)), std::max<std::int64_t>(h - 2, 0));
  const std::int64_t x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  const double fx = x - static_cast<double>(x0), fy = y - static_cast<double>(y0);
  const double* r0 = s.texels + y0 * w;
  const double* r1 = s.texels + y1 * w;
  const double top = r0[x0] * (1.0 - fx) + r0[x1] * fx;
  const double bottom = r1[x0] * (1.0 - fx) + r1[x1] * fx;
  return top * (1.0 - fy) + bottom * fy;
}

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

void accumulate_grey(const std::vector<SurfaceShading>& surfaces, double background, const LightingTerms* lighting,
                     const HitBuffers& hits, std::size_t n, double* accumulated) {
  check_buffers(surfaces, lighting, hits);
  const std::int64_t count = static_cast<std::int64_t>(surfaces.size());
  for (std::size_t p = 0; p < n; ++p) {
    const std::int32_t i = hits.hit[p];
    if (i < 0) {
      accumulated[p] += background;   // the background is not lit
      continue;
    }
    if (i >= count)
      throw std::invalid_argument("accumulate_grey: hit index " + std::to_string(i) + " of " +
                                  std::to_string(count) + " surfaces");
    const SurfaceShading& s = surfaces[static_cast<std::size_t>(i)];
    double value = s.albedo;
    if (s.kind == SurfaceShading::Kind::image)
      value = s.albedo * bilinear(s, hits.texture[2 * p], hits.texture[2 * p + 1]);
    else if (s.kind == SurfaceShading::Kind::checker)
      value = s.albedo * checker(s, hits.texture[2 * p], hits.texture[2 * p + 1]);
    if (lighting != nullptr) value *= irradiance(*lighting, hits, p);
    accumulated[p] += value;
  }
}

}  // namespace rtsceres
