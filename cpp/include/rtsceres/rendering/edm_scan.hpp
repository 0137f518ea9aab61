// Reflectorless EDM scans: the EDM ray of every pointing of a two-joint model cast against a
// SceneGeometry, the rays made from the batched tool poses while they are cast.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "rtsceres/kinematics/kinematic_model.hpp"
#include "rtsceres/rendering/scene_geometry.hpp"

namespace rtsceres {

/// The pointings of a scan: pointing (r, c) of a rows x cols grid is the pair of control readings
/// (phi[i], theta[i]) (rad), i = r cols + c. The pointings are cast in packets of neighbours:
/// along the rows (pointings (r .. r + K - 1, c)) if `packets_along_rows`, else consecutive i
/// (along the columns, and on from one row to the next); neighbouring packets go to Embree as one
/// stream of 32 rays, which traverses the BVH together. A packet traverses fastest when its rays
/// meet the scene close together: on level ground neighbours in elevation land far apart near the
/// horizon, neighbours in azimuth do not.
struct ScanPointings {
  const double* phi;
  const double* theta;
  std::size_t rows;
  std::size_t cols;
  bool packets_along_rows = false;
};

/// Where scan_edm writes, one entry per pointing (caller-owned, rows x cols long):
/// - distance: the true distance (m) from the EDM's origin along its axis to the first surface,
///   +inf for a miss (the EDM reading of it is EdmError::reading of this);
/// - geometry: mesh index of the surface hit, -1 for a miss;
/// - intensity: reflectivity[geometry] x |cos| of the angle of incidence, 0 for a miss;
/// - points (rows x cols x 3): origin + distance x axis, NaN for a miss.
struct ScanBuffers {
  double* distance;
  std::int32_t* geometry;
  double* intensity;
  double* points;
};

/// Casts the EDM ray of `tool` of the two-joint `model` at every pointing: from the tool pose's
/// translation t along its third column z (the line of KinematicModel::edm_points, t + d z, eq.
/// 11; the control readings inverted for encoder errors first), with the hits refined in double
/// precision as cast_rays refines them, so the points lie on the surfaces to round-off.
/// `reflectivity`: one value per mesh of `scene`. `threads` <= 0: one per hardware thread.
/// Throws std::invalid_argument for a model that is not valid or not two-joint, an unknown tool or
/// a non-finite angle (nothing is written then).
void scan_edm(const SceneGeometry& scene, const KinematicModel& model, const std::string& tool,
              const ScanPointings& pointings, const double* reflectivity, const ScanBuffers& out, int threads = 0);

}  // namespace rtsceres
