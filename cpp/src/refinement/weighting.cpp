#include "refinement/weighting.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/Cholesky>

#include "refinement/optimize_options.hpp"
#include "rtsceres/errors.hpp"

namespace rtsceres {
namespace refinement {
namespace {

/// A position covariance is accepted as symmetric up to this fraction of its largest entry: a
/// few roundings of the products it is assembled from (J Sigma J^T), far below any asymmetry
/// that would be a mistake.
constexpr double kCovarianceSymmetryTolerance = 1e-12;

}  // namespace

void validate_problem(const KinematicModel& start, const std::vector<Observation>& observations,
                      const OptimizeOptions& options) {
  validate_options(options);
  start.validate();
  const std::size_t J = start.dof();
  if (J > 16) throw std::invalid_argument("optimize handles up to 16 joints, the model has " + std::to_string(J));
  require(options.gauge == Gauge::kFree || J >= 2,
          "gauge='fixed' needs at least two joints (it holds d and gamma_offset of the first joint and all of the "
          "last); use gauge='free' for a one-joint model");
  require(!observations.empty(), "no observations: pass at least one measured point");
}

WeightedObservations weigh_observations(const KinematicModel& start, const std::vector<Observation>& observations,
                                        const OptimizeOptions& options) {
  const std::size_t J = start.dof();
  for (const auto& [name, w] : options.tool_weights) {
    start.tool(name);  // throws, naming the known tools
    if (!(std::isfinite(w) && w >= 0.0))
      throw std::invalid_argument("tool weight of '" + name + "' must be finite and >= 0, got " + fmt(w));
  }
  WeightedObservations weighted;
  weighted.weight.resize(observations.size());
  // What depends only on the tool's name, for the tool of the observation before: a recording's
  // points come tool by tool, so the name lookups run once per run of equal names.
  const std::string* last_tool = nullptr;
  bool last_has_camera = false;
  double last_tool_weight = 1.0;
  for (std::size_t i = 0; i < observations.size(); ++i) {
    // Messages are built only on failure: this loop runs over every point of a full grid.
    const Observation& o = observations[i];
    auto fail = [i](const std::string& what) {
      throw std::invalid_argument("observation " + std::to_string(i) + ": " + what);
    };
    if (o.controls.size() != J)
      fail(std::to_string(o.controls.size()) + " control values, but the model has " + std::to_string(J) + " joints");
    for (double q : o.controls)
      if (!std::isfinite(q)) fail("a control angle is NaN or Inf; pass radians");
    if (!last_tool || o.tool != *last_tool) {
      if (start.tools.find(o.tool) == start.tools.end()) {
        try {
          start.tool(o.tool);
        } catch (const std::invalid_argument& e) {
          fail(e.what());
        }
      }
      last_tool = &o.tool;
      last_has_camera = start.cameras.find(o.tool) != start.cameras.end();
      const auto tw = options.tool_weights.find(o.tool);
      last_tool_weight = tw == options.tool_weights.end() ? 1.0 : tw->second;
    }
    if (!o.local.allFinite()) fail("local point contains NaN or Inf");
    if (o.source == PointSource::kEdmReading && !(std::isfinite(o.distance) && o.distance > 0.0))
      fail("an EDM reading must be a finite distance > 0 m, got " + fmt(o.distance));
    if (o.source == PointSource::kPixel) {
      if (!(std::isfinite(o.distance) && o.distance > 0.0))
        fail("a pixel's ray length must be a finite distance > 0 m, got " + fmt(o.distance));
      if (!o.pixel.allFinite()) fail("pixel contains NaN or Inf");
      if (!last_has_camera)
        fail("a pixel observation of tool '" + o.tool + "' needs the model's camera of that name; the model has "
             "none (give it CameraIntrinsics, or pass the tool-frame point)");
    }
    if (!o.measured.allFinite()) fail("measured point contains NaN or Inf");
    if (!(std::isfinite(o.weight) && o.weight >= 0.0)) fail("weight must be finite and >= 0, got " + fmt(o.weight));
    weighted.weight[i] = o.weight * last_tool_weight;
  }
  // The tools of the points of positive weight, numbered in name order, and each point's number;
  // a point with the tool of the point before takes its number without a lookup by name.
  weighted.tool_of.assign(observations.size(), -1);
  const Observation* before = nullptr;   // the last point of positive weight
  for (std::size_t i = 0; i < observations.size(); ++i) {
    if (!(weighted.weight[i] > 0.0)) continue;
    const Observation& o = observations[i];
    if (!before || o.tool != before->tool) weighted.tool_index.emplace(o.tool, 0), before = &o;
  }
  require(!weighted.tool_index.empty(), "every observation has weight 0; nothing to fit");
  for (auto& [name, index] : weighted.tool_index) {
    index = static_cast<int>(weighted.tools.size());
    weighted.tools.push_back(name);
    const auto camera = start.cameras.find(name);
    weighted.cameras.push_back(camera == start.cameras.end() ? nullptr : &camera->second);
  }
  before = nullptr;
  int before_index = -1;
  for (std::size_t i = 0; i < observations.size(); ++i) {
    if (!(weighted.weight[i] > 0.0)) continue;
    const Observation& o = observations[i];
    if (!before || o.tool != before->tool) before_index = weighted.tool_index.at(o.tool), before = &o;
    weighted.tool_of[i] = before_index;
  }
  return weighted;
}

std::vector<Eigen::MatrixXd> whitening_matrices(const OptimizeOptions& options,
                                                const std::vector<std::vector<std::size_t>>& positions) {
  std::vector<Eigen::MatrixXd> whitening;
  if (options.position_covariances.empty()) return whitening;
  require(options.loss == Loss::kNone,
          "position_covariances need loss='none': a robust loss acts on single points, the covariance on a "
          "whole position");
  const std::size_t P = positions.size();
  require(options.position_covariances.size() == P,
          "position_covariances has " + std::to_string(options.position_covariances.size()) +
              " matrices, but the observations of positive weight have " + std::to_string(P) + " control positions");
  whitening.reserve(P);
  for (std::size_t p = 0; p < P; ++p) {
    const Eigen::MatrixXd& C = options.position_covariances[p];
    const Eigen::Index m = 3 * static_cast<Eigen::Index>(positions[p].size());
    const std::string which = "position_covariances[" + std::to_string(p) + "]";
    require(C.rows() == m && C.cols() == m, which + " must be " + std::to_string(m) + " x " + std::to_string(m) +
                                                " (3 per point of that position), got " + std::to_string(C.rows()) +
                                                " x " + std::to_string(C.cols()));
    require(C.allFinite(), which + " contains NaN or Inf");
    // Symmetric to round-off of its largest entry (it is usually assembled from products).
    require((C - C.transpose()).cwiseAbs().maxCoeff() <= kCovarianceSymmetryTolerance * C.cwiseAbs().maxCoeff(),
            which + " is not symmetric");
    const Eigen::LLT<Eigen::MatrixXd> llt(C);
    require(llt.info() == Eigen::Success,
            which + " is not positive definite; give every direction some noise (e.g. an isotropic floor)");
    whitening.push_back(llt.matrixL().solve(Eigen::MatrixXd::Identity(m, m)));
  }
  return whitening;
}

}  // namespace refinement

std::vector<std::vector<std::size_t>> group_positions(const std::vector<Observation>& observations,
                                                      const std::vector<double>& weights) {
  require(weights.size() == observations.size(),
          "group_positions: " + std::to_string(weights.size()) + " weights for " +
              std::to_string(observations.size()) + " observations; pass one weight per observation");
  std::map<std::vector<double>, std::size_t> position_of;  // controls -> index into `positions`
  std::vector<std::vector<std::size_t>> positions;
  const std::vector<double>* last_controls = nullptr;  // a recording's points come position by position
  std::size_t last = 0;
  for (std::size_t i = 0; i < observations.size(); ++i) {
    if (!(weights[i] > 0.0)) continue;
    if (last_controls && *last_controls == observations[i].controls) {
      positions[last].push_back(i);
      continue;
    }
    const auto [it, inserted] = position_of.try_emplace(observations[i].controls, positions.size());
    if (inserted) {
      // As many points as the position before: a grid's positions have the same number.
      const std::size_t expected = positions.empty() ? 0 : positions.back().size();
      positions.emplace_back();
      positions.back().reserve(expected);
    }
    positions[it->second].push_back(i);
    last_controls = &observations[i].controls;
    last = it->second;
  }
  return positions;
}

}  // namespace rtsceres
