// The refinement's inversions of sensor readings, remembered per thread (PositionCost): every
// control position sees the same few pixels and EDM distances, and a pass over the positions
// evaluates them all at the same sensor terms. Private to the library; included by
// optimize_cost.cpp and position_gram.cpp.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cmath>
#include <cstring>
#include <vector>

#include <Eigen/Core>

#include "sensors/sensor_terms.hpp"

namespace rtsceres::detail {

/// The readings' inversions repeat: every position sees the same few pixels (an image grid) and
/// EDM distances, and a pass evaluates all positions at the same sensor terms. Each thread keeps
/// the last inversions, keyed by their exact inputs (bit for bit), so a repeat costs a lookup and
/// returns what the computation would.
/// 16 sets of 4 entries (direct mapping let two of an image grid's 9 pixels share a slot and
/// evict each other on every position).
constexpr std::size_t kReadingCacheSets = 16;
constexpr std::size_t kReadingCacheWays = 4;

struct PixelEntry {
  double key[8];  // k1, k2, k3, p1, p2, x_d, distance
  bool valid = false, with_jacobian = false, ok = false;
  double local[3];
  double d_local[15];  // column-major 3 x 5: D = d local / d (k1, k2, k3, p1, p2)
  // With the Jacobian, what the normal equations from moments take of it (position_gram.cpp):
  double lens_gram[25];   // D^T D, 5 x 5
  double lens_cross[15];  // column-major 3 x 5: local x D.col(l)
};

struct EdmEntry {
  double key[5];  // scale, cyclic cos, cyclic sin (0 without), wavelength, reading
  bool valid = false, ok = false;
  double d = 0.0, denominator = 1.0;
  double cyclic[2] = {0.0, 0.0};  // cos and sin of 2 pi d / wavelength (0 without a cyclic block)
};

/// Harmonics per joint whose inversions are remembered (more are computed each time).
constexpr std::size_t kCachedHarmonics = 4;

struct EncoderEntry {
  double key[3 * kCachedHarmonics + 1];  // per harmonic: h, cos, sin coefficient; then the reading
  std::size_t n = 0;                     // the key's length
  bool valid = false, ok = false;
  double psi = 0.0, denominator = 1.0;
  double partial[kCachedHarmonics][2];  // d psi / d (cos, sin) of each harmonic
};

template <typename Entry>
struct ReadingCache {
  Entry entries[kReadingCacheSets][kReadingCacheWays];
  unsigned char next[kReadingCacheSets] = {};  // the way a miss replaces, in turn
};

inline thread_local ReadingCache<PixelEntry> pixel_cache;
inline thread_local ReadingCache<EdmEntry> edm_cache;
inline thread_local ReadingCache<EncoderEntry> encoder_cache;

inline std::size_t set_of(const double* key, std::size_t n) {
  std::uint64_t h = 0;
  for (std::size_t i = 0; i < n; ++i) {
    std::uint64_t bits;
    std::memcpy(&bits, key + i, sizeof bits);
    h = (h ^ bits) * 0x9E3779B97F4A7C15ull;
  }
  return static_cast<std::size_t>(h >> 60) % kReadingCacheSets;
}

/// Whether n doubles are the same bits (memcmp without its call: the keys are a few words).
inline bool same_bits(const double* a, const double* b, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) {
    std::uint64_t x, y;
    std::memcpy(&x, a + i, sizeof x);
    std::memcpy(&y, b + i, sizeof y);
    if (x != y) return false;
  }
  return true;
}

/// The entry of `key` (n doubles, compared bit for bit) if `usable` accepts it, else the entry
/// to overwrite (*hit false).
template <typename Entry, typename Usable>
Entry& lookup(ReadingCache<Entry>& cache, const double* key, std::size_t n, Usable usable, bool* hit) {
  const std::size_t set = set_of(key, n);
  for (Entry& e : cache.entries[set])
    if (e.valid && usable(e) && same_bits(e.key, key, n)) {
      *hit = true;
      return e;
    }
  *hit = false;
  return cache.entries[set][cache.next[set]++ % kReadingCacheWays];
}

/// The entry of a pixel (with the Jacobian and its products if `jacobian`), looked up or filled;
/// valid until the next lookup of this thread. entry->ok false: the pixel cannot be inverted.
inline const PixelEntry* pixel_entry(const double* radial, const double* tangential, const Eigen::Vector2d& x_d,
                                     double distance, bool jacobian) {
  const double key[8] = {radial[0], radial[1], radial[2], tangential[0], tangential[1], x_d.x(), x_d.y(), distance};
  bool hit = false;
  PixelEntry& e = lookup(pixel_cache, key, 8, [&](const PixelEntry& c) { return c.with_jacobian || !jacobian; }, &hit);
  if (hit) return &e;
  Eigen::Vector3d local;
  Eigen::Matrix<double, 3, 5> d = Eigen::Matrix<double, 3, 5>::Zero();
  const bool ok = pixel_point(radial, tangential, x_d, distance, &local, jacobian ? &d : nullptr);
  std::memcpy(e.key, key, sizeof key);
  e.valid = true;
  e.with_jacobian = jacobian;
  e.ok = ok;
  if (ok) {
    Eigen::Map<Eigen::Vector3d>(e.local) = local;
    Eigen::Map<Eigen::Matrix<double, 3, 5>>(e.d_local) = d;
    Eigen::Map<Eigen::Matrix<double, 5, 5>>(e.lens_gram) = d.transpose() * d;
    for (int l = 0; l < 5; ++l) Eigen::Map<Eigen::Vector3d>(e.lens_cross + 3 * l) = local.cross(d.col(l));
  }
  return &e;
}

inline bool cached_pixel_point(const double* radial, const double* tangential, const Eigen::Vector2d& x_d, double distance,
                               Eigen::Vector3d* local, Eigen::Matrix<double, 3, 5>* d_local) {
  const PixelEntry* e = pixel_entry(radial, tangential, x_d, distance, d_local != nullptr);
  if (!e->ok) return false;
  *local = Eigen::Map<const Eigen::Vector3d>(e->local);
  if (d_local) *d_local = Eigen::Map<const Eigen::Matrix<double, 3, 5>>(e->d_local);
  return true;
}

/// edm_true_distance, remembered, and with a cyclic block cos and sin of 2 pi d / wavelength in
/// phase[0], phase[1] (else 0).
inline bool cached_edm_true_distance(const double* scale, const double* cyclic, double wavelength, double reading, double* d,
                                     double* denominator, double* phase) {
  const double key[5] = {scale[0], cyclic ? cyclic[0] : 0.0, cyclic ? cyclic[1] : 0.0, cyclic ? wavelength : 0.0,
                         reading};
  // Without a cyclic block the key holds wavelength 0, which no cyclic block has (it needs > 0).
  bool hit = false;
  EdmEntry& e = lookup(edm_cache, key, 5, [](const EdmEntry&) { return true; }, &hit);
  if (hit) {
    *d = e.d;
    *denominator = e.denominator;
    phase[0] = e.cyclic[0];
    phase[1] = e.cyclic[1];
    return e.ok;
  }
  const bool ok = edm_true_distance(scale, cyclic, wavelength, reading, d, denominator);
  std::memcpy(e.key, key, sizeof key);
  e.valid = true;
  e.ok = ok;
  e.d = *d;
  e.denominator = *denominator;
  e.cyclic[0] = e.cyclic[1] = 0.0;
  if (ok && cyclic) {
    const double a = 2.0 * M_PI * *d / wavelength;
    e.cyclic[0] = std::cos(a);
    e.cyclic[1] = std::sin(a);
  }
  phase[0] = e.cyclic[0];
  phase[1] = e.cyclic[1];
  return ok;
}

/// d psi / d (cos, sin) of harmonic h at true angle psi: -(cos h psi, sin h psi) / (1 + e'(psi)).
inline void encoder_partial(int h, double psi, double denominator, double* partial) {
  const double a = h * psi;
  partial[0] = -std::cos(a) / denominator;
  partial[1] = -std::sin(a) / denominator;
}

/// encoder_true_angle and, per harmonic, its encoder_partial (partial[2 i], partial[2 i + 1]),
/// remembered: a grid's positions share their few readings of each joint.
inline bool cached_encoder_true_angle(const std::vector<int>& harmonics, const double* const* c, double q, double* psi,
                                      double* denominator, double* partial) {
  const std::size_t H = harmonics.size();
  if (H > kCachedHarmonics) {
    if (!encoder_true_angle(harmonics, c, q, psi, denominator)) return false;
    for (std::size_t i = 0; i < H; ++i) encoder_partial(harmonics[i], *psi, *denominator, partial + 2 * i);
    return true;
  }
  double key[3 * kCachedHarmonics + 1];
  for (std::size_t i = 0; i < H; ++i) {
    key[3 * i] = harmonics[i];
    key[3 * i + 1] = c[i][0];
    key[3 * i + 2] = c[i][1];
  }
  key[3 * H] = q;
  const std::size_t n = 3 * H + 1;
  // The key's length is part of it (joints may have different numbers of harmonics).
  bool hit = false;
  EncoderEntry& e = lookup(encoder_cache, key, n, [n](const EncoderEntry& c) { return c.n == n; }, &hit);
  if (hit) {
    *psi = e.psi;
    *denominator = e.denominator;
    std::memcpy(partial, e.partial, H * sizeof e.partial[0]);
    return e.ok;
  }
  const bool ok = encoder_true_angle(harmonics, c, q, psi, denominator);
  std::memcpy(e.key, key, n * sizeof(double));
  e.n = n;
  e.valid = true;
  e.ok = ok;
  e.psi = *psi;
  e.denominator = *denominator;
  if (ok)
    for (std::size_t i = 0; i < H; ++i) encoder_partial(harmonics[i], *psi, *denominator, e.partial[i]);
  std::memcpy(partial, e.partial, H * sizeof e.partial[0]);
  return ok;
}

}  // namespace rtsceres::detail
