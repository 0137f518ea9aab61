// The refinement's inversions of sensor readings, remembered per thread (PositionCost): every
// control position sees the same few pixels and EDM distances, and a pass over the positions
// evaluates them all at the same sensor terms. Private to the library; included by
// optimize_cost.cpp only.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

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
  double d_local[15];  // column-major 3 x 5
};

struct EdmEntry {
  double key[5];  // scale, cyclic cos, cyclic sin (0 without), wavelength, reading
  bool valid = false, ok = false;
  double d = 0.0, denominator = 1.0;
};

template <typename Entry>
struct ReadingCache {
  Entry entries[kReadingCacheSets][kReadingCacheWays];
  unsigned char next[kReadingCacheSets] = {};  // the way a miss replaces, in turn
};

inline thread_local ReadingCache<PixelEntry> pixel_cache;
inline thread_local ReadingCache<EdmEntry> edm_cache;

inline std::size_t set_of(const double* key, std::size_t n) {
  std::uint64_t h = 0;
  for (std::size_t i = 0; i < n; ++i) {
    std::uint64_t bits;
    std::memcpy(&bits, key + i, sizeof bits);
    h = (h ^ bits) * 0x9E3779B97F4A7C15ull;
  }
  return static_cast<std::size_t>(h >> 60) % kReadingCacheSets;
}

/// The entry of `key` (n doubles, compared bit for bit) if `usable` accepts it, else the entry
/// to overwrite (*hit false).
template <typename Entry, typename Usable>
Entry& lookup(ReadingCache<Entry>& cache, const double* key, std::size_t n, Usable usable, bool* hit) {
  const std::size_t set = set_of(key, n);
  for (Entry& e : cache.entries[set])
    if (e.valid && usable(e) && std::memcmp(e.key, key, n * sizeof(double)) == 0) {
      *hit = true;
      return e;
    }
  *hit = false;
  return cache.entries[set][cache.next[set]++ % kReadingCacheWays];
}

inline bool cached_pixel_point(const double* radial, const double* tangential, const Eigen::Vector2d& x_d, double distance,
                        Eigen::Vector3d* local, Eigen::Matrix<double, 3, 5>* d_local) {
  const double key[8] = {radial[0], radial[1], radial[2], tangential[0], tangential[1], x_d.x(), x_d.y(), distance};
  bool hit = false;
  PixelEntry& e = lookup(pixel_cache, key, 8, [&](const PixelEntry& c) { return c.with_jacobian || !d_local; }, &hit);
  if (hit) {
    if (!e.ok) return false;
    *local = Eigen::Map<const Eigen::Vector3d>(e.local);
    if (d_local) *d_local = Eigen::Map<const Eigen::Matrix<double, 3, 5>>(e.d_local);
    return true;
  }
  Eigen::Matrix<double, 3, 5> d = Eigen::Matrix<double, 3, 5>::Zero();
  const bool ok = pixel_point(radial, tangential, x_d, distance, local, d_local ? &d : nullptr);
  std::memcpy(e.key, key, sizeof key);
  e.valid = true;
  e.with_jacobian = d_local != nullptr;
  e.ok = ok;
  if (ok) {
    Eigen::Map<Eigen::Vector3d>(e.local) = *local;
    Eigen::Map<Eigen::Matrix<double, 3, 5>>(e.d_local) = d;
    if (d_local) *d_local = d;
  }
  return ok;
}

inline bool cached_edm_true_distance(const double* scale, const double* cyclic, double wavelength, double reading, double* d,
                              double* denominator) {
  const double key[5] = {scale[0], cyclic ? cyclic[0] : 0.0, cyclic ? cyclic[1] : 0.0, cyclic ? wavelength : 0.0,
                         reading};
  // Without a cyclic block the key holds wavelength 0, which no cyclic block has (it needs > 0).
  bool hit = false;
  EdmEntry& e = lookup(edm_cache, key, 5, [](const EdmEntry&) { return true; }, &hit);
  if (hit) {
    *d = e.d;
    *denominator = e.denominator;
    return e.ok;
  }
  const bool ok = edm_true_distance(scale, cyclic, wavelength, reading, d, denominator);
  std::memcpy(e.key, key, sizeof key);
  e.valid = true;
  e.ok = ok;
  e.d = *d;
  e.denominator = *denominator;
  return ok;
}

}  // namespace rtsceres::detail
