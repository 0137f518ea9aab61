#include "refinement/sensor_plan.hpp"

#include <algorithm>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

#include <Eigen/Core>

#include "refinement/optimize_options.hpp"

namespace rtsceres::refinement {
namespace {

using Vec3 = Eigen::Vector3d;

/// The lens terms of a camera are candidates (sensors 'identified') only when its observed pixels
/// reach at least this fraction of the image corners' distance from the principal point: the
/// distortion polynomial grows up to r^6, and fitted near the centre alone (the paper's pixels
/// one pixel apart) it would be extrapolated to corners it never saw, by (1 / fraction)^6.
constexpr double kLensCoverage = 0.5;

}  // namespace

SensorPlan plan_sensor_terms(const KinematicModel& start, const std::vector<Observation>& observations,
                             const WeightedObservations& weighted, const OptimizeOptions& options) {
  SensorPlan plan;
  plan.distortion.assign(weighted.tools.size(), 0);
  if (options.sensors == SensorTerms::kNone) return plan;
  const std::size_t J = start.dof();
  std::vector<std::vector<int>> harmonics(J);
  bool any = false;
  for (std::size_t k = 0; k < J; ++k) {
    std::vector<int>& h = harmonics[k];
    for (int i = 1; i <= options.encoder_harmonics; ++i) h.push_back(i);
    if (!start.encoders.empty())
      for (const EncoderHarmonic& e : start.encoders[k].harmonics) h.push_back(e.harmonic);
    std::sort(h.begin(), h.end());
    h.erase(std::unique(h.begin(), h.end()), h.end());
    any = any || !h.empty();
  }
  if (any) plan.harmonics = std::move(harmonics);
  // A camera's lens terms are candidates when its observed pixels reach towards the image
  // corners (image_coverage).
  std::vector<double> reach(weighted.tools.size(), 0.0);
  for (std::size_t i = 0; i < observations.size(); ++i) {
    if (!(weighted.weight[i] > 0.0)) continue;
    const Observation& o = observations[i];
    if (o.source == PointSource::kEdmReading) plan.edm = true;
    if (o.source == PointSource::kPixel) {
      const int t = weighted.tool_of[i];
      reach[t] = std::max(reach[t], weighted.cameras[t]->normalized(o.pixel.x(), o.pixel.y()).norm());
    }
  }
  for (std::size_t t = 0; t < weighted.tools.size(); ++t) {
    if (reach[t] == 0.0) continue;
    const CameraIntrinsics& camera = start.camera(weighted.tools[t]);
    double corner = 0.0;
    for (double u : {0.0, camera.width - 1.0})
      for (double v : {0.0, camera.height - 1.0}) corner = std::max(corner, camera.normalized(u, v).norm());
    plan.distortion[t] = options.sensors == SensorTerms::kAll ||
                         (camera.width > 0 && camera.height > 0 && reach[t] >= kLensCoverage * corner);
    if (!plan.distortion[t]) {
      std::ostringstream why;
      why.precision(2);
      why << "lens distortion of '" << weighted.tools[t] << "' not estimated: ";
      if (camera.width > 0 && camera.height > 0)
        why << "its pixels reach " << reach[t] / corner << " of the way to the image corners (needs " << kLensCoverage
            << "); record a pixel grid over the image (record(..., image_grid=(nu, nv)))";
      else
        why << "the camera has no image size";
      plan.notes.push_back(why.str());
    }
  }
  if (plan.edm) {
    const EdmError& e = start.edm;
    plan.cyclic_wavelength = options.edm_cyclic_wavelength > 0.0 ? options.edm_cyclic_wavelength : e.cyclic_wavelength;
    const bool start_cyclic = e.cyclic_cos != 0.0 || e.cyclic_sin != 0.0;
    if (start_cyclic && plan.cyclic_wavelength != e.cyclic_wavelength)
      throw std::invalid_argument("edm_cyclic_wavelength = " + fmt(options.edm_cyclic_wavelength) +
                                  " m differs from the start model's cyclic error wavelength " +
                                  fmt(e.cyclic_wavelength) + " m; pass 0 to keep the model's");
  }
  return plan;
}

std::vector<Observation> resolve_readings(const KinematicModel& start, std::vector<Observation> observations,
                                          const WeightedObservations& weighted, const SensorPlan& plan) {
  std::vector<Observation> resolved = std::move(observations);
  if (!plan.has_encoders() && start.has_encoder_errors()) {
    // One batched inversion of every control reading (n x dof, row-major).
    const std::size_t J = start.dof();
    std::vector<double> q(resolved.size() * J);
    for (std::size_t i = 0; i < resolved.size(); ++i) std::copy_n(resolved[i].controls.data(), J, q.data() + i * J);
    start.true_controls(q.data(), resolved.size(), q.data());
    for (std::size_t i = 0; i < resolved.size(); ++i) std::copy_n(q.data() + i * J, J, resolved[i].controls.data());
  }
  for (std::size_t i = 0; i < resolved.size(); ++i) {
    Observation& o = resolved[i];
    if (o.source == PointSource::kEdmReading) {
      o.local = Vec3(0.0, 0.0, start.edm.true_distance(o.distance));
      if (!plan.edm) o.source = PointSource::kToolPoint;
    } else if (o.source == PointSource::kPixel) {
      const int t = weighted.tool_of[i];   // -1 for a point of weight 0, whose tool may be fitted by none
      const CameraIntrinsics& camera = t >= 0 ? *weighted.cameras[t] : start.camera(o.tool);
      try {
        o.local = o.distance * camera.ray(o.pixel.x(), o.pixel.y());
      } catch (const std::invalid_argument& e) {
        throw std::invalid_argument("observation " + std::to_string(i) + ": " + e.what());
      }
      if (t < 0 || !plan.distortion[t]) o.source = PointSource::kToolPoint;
    }
  }
  return resolved;
}

}  // namespace rtsceres::refinement
