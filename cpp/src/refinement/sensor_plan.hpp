// Which sensor terms the refinement estimates (OptimizeOptions::sensors), and the readings of
// those it does not resolved at the start model's sensor values.
#pragma once

#include <string>
#include <vector>

#include "refinement/weighting.hpp"
#include "rtsceres/kinematics/kinematic_model.hpp"
#include "rtsceres/refinement/optimize.hpp"

namespace rtsceres::refinement {

/// Which sensor terms get parameter blocks (OptimizeOptions::sensors): none with kNone, else
/// every candidate; each starts at the start model's value.
struct SensorPlan {
  std::vector<std::vector<int>> harmonics;  // per joint (empty vector: no encoder blocks at all)
  bool edm = false;                         // scale (and cyclic if cyclic_wavelength > 0)
  double cyclic_wavelength = 0.0;
  std::vector<char> distortion;             // per weighted tool: a camera seen through pixels
  std::vector<std::string> notes;           // why a term is not a candidate
  bool has_encoders() const { return !harmonics.empty(); }
};

SensorPlan plan_sensor_terms(const KinematicModel& start, const std::vector<Observation>& observations,
                             const WeightedObservations& weighted, const OptimizeOptions& options);

/// The observations with what the plan does not estimate resolved at the start model's sensor
/// values: true control angles (no encoder blocks), the tool-frame point of an EDM reading (no
/// EDM blocks) or of a pixel (no lens blocks of its tool), which then count as kToolPoint.
/// `local` is also filled in for the points that stay readings (the start's value), for the gauge.
/// Resolved in place: pass a copy, or observations the caller no longer needs (std::move).
std::vector<Observation> resolve_readings(const KinematicModel& start, std::vector<Observation> observations,
                                          const WeightedObservations& weighted, const SensorPlan& plan);

}  // namespace rtsceres::refinement
