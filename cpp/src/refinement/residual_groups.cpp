#include "refinement/residual_groups.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <stdexcept>
#include <thread>
#include <utility>

namespace rtsceres::refinement {
namespace {

// Residual rows per group of positions presented to Ceres by its normal equations
// (NormalEquationsCost): at least 4096 rows (~90 positions of a 3 x 3 image grid with 6 EDM
// distances, ~18 of a 9 x 7 one with 11), and on larger problems at most kMaxGroups groups:
// each group costs a factorisation of its normal equations and Ceres's own work on its n + 1
// rows per evaluation (27 groups of a 60 x 34 grid took ~10% of the fit), while 8 are enough
// for Ceres's threads to share them. The groups depend on the problem alone, never on the
// number of threads, so that threads do not change the result.
constexpr int kGroupRows = 4096;
constexpr int kMaxGroups = 8;

}  // namespace

std::unique_ptr<ceres::LossFunction> make_loss(const OptimizeOptions& options) {
  if (options.loss == Loss::kHuber) return std::make_unique<ceres::HuberLoss>(options.loss_scale);
  if (options.loss == Loss::kCauchy) return std::make_unique<ceres::CauchyLoss>(options.loss_scale);
  return nullptr;
}

namespace {

/// The sensor blocks a position's points see (SensorLayout), appended to its block `index`.
void add_sensor_layout(PositionBlock& block, const ParameterBlocks& pb, const SensorPlan& plan, std::vector<int>& index) {
  SensorLayout& S = block.sensors;
  if (!pb.harmonic.empty()) {
    S.encoder_harmonics = plan.harmonics;
    for (const std::vector<int>& joint : pb.harmonic) index.insert(index.end(), joint.begin(), joint.end());
  }
  bool edm_points = false;
  std::vector<char> pixel_points(block.num_tools, 0);
  for (const PointObservation& pt : block.points) {
    edm_points = edm_points || pt.source == PointSource::kEdmReading;
    if (pt.source == PointSource::kPixel) pixel_points[pt.tool] = 1;
  }
  if (edm_points) {
    S.edm = true;
    index.push_back(pb.edm_scale);
    if (pb.edm_cyclic >= 0) {
      S.cyclic_wavelength = plan.cyclic_wavelength;
      index.push_back(pb.edm_cyclic);
    }
  }
  S.distortion = pixel_points;
  for (int t = 0; t < block.num_tools; ++t) {
    if (!pixel_points[t]) continue;
    const int global = block.global_tool[t];
    index.push_back(pb.radial[global]);
    index.push_back(pb.tangential[global]);
  }
}

/// One PositionCost over the observations `members` (all at `controls`), whitened if
/// `sqrt_information` is given.
ResidualBlock make_residual_block(const ParameterBlocks& pb, const ResidualInputs& in, const std::vector<double>& controls,
                                  const std::vector<std::size_t>& members, const Eigen::MatrixXd* sqrt_information) {
  const int T = static_cast<int>(in.weighted.tools.size());
  PositionBlock block;
  block.rotations = in.options.rotations;
  block.controls = controls;
  block.base_chart = pb.blocks[0].chart;
  std::vector<int> local_tool(T, -1);
  block.points.reserve(members.size());
  block.tool_charts.reserve(T);
  std::vector<int> index = {0, 1};
  // The base, joints, tools and the sensor blocks (add_sensor_layout), allocated once.
  std::size_t sensor_blocks = 2 + 2 * static_cast<std::size_t>(T);
  for (const std::vector<int>& joint : pb.harmonic) sensor_blocks += joint.size();
  index.reserve(2 + 2 * pb.num_joints + 2 * T + sensor_blocks);
  for (std::size_t k = 0; k < 2 * pb.num_joints; ++k) index.push_back(static_cast<int>(2 + k));
  for (std::size_t i : members) {
    const Observation& o = in.observations[i];
    const int t = in.weighted.tool_of[i];
    if (local_tool[t] < 0) {
      local_tool[t] = block.num_tools++;
      block.global_tool.push_back(t);
      block.tool_charts.push_back(pb.tool_rotation(t).chart);
      index.push_back(static_cast<int>(pb.tool_rotation_index(t)));
      index.push_back(static_cast<int>(pb.tool_rotation_index(t) + 1));
    }
    PointObservation pt{local_tool[t], o.local, o.measured, std::sqrt(in.weighted.weight[i])};
    pt.source = o.source;
    pt.distance = o.distance;
    if (o.source == PointSource::kPixel) pt.normalized = in.weighted.cameras[t]->normalized(o.pixel.x(), o.pixel.y());
    block.points.push_back(pt);
  }
  add_sensor_layout(block, pb, in.plan, index);
  std::unique_ptr<ceres::CostFunction> cost = make_position_cost(std::move(block), in.options.derivatives);
  if (sqrt_information) cost = whiten(std::move(cost), *sqrt_information);
  return {std::move(cost), std::move(index)};
}

}  // namespace

std::vector<ResidualBlock> make_residual_blocks(const ParameterBlocks& pb, const ResidualInputs& in) {
  std::vector<ResidualBlock> residual_blocks;
  for (std::size_t p = 0; p < in.positions.size(); ++p) {
    const std::vector<std::size_t>& members = in.positions[p];
    const std::vector<double>& controls = in.observations[members.front()].controls;
    if (in.per_point) {
      for (std::size_t i : members) residual_blocks.push_back(make_residual_block(pb, in, controls, {i}, nullptr));
    } else {
      residual_blocks.push_back(
          make_residual_block(pb, in, controls, members, in.whitening.empty() ? nullptr : &in.whitening[p]));
    }
  }
  return residual_blocks;
}

ceres::Problem::Options problem_options() {
  ceres::Problem::Options o;
  o.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;  // ResidualBlock and the groups own them
  o.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  o.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  o.enable_fast_removal = false;
  return o;
}

FreeParameters free_columns(const ParameterBlocks& pb) {
  FreeParameters free;
  free.column.assign(pb.blocks.size(), {-1, -1, -1});
  for (std::size_t bi = 0; bi < pb.blocks.size(); ++bi)
    for (int i = 0; i < pb.blocks[bi].size; ++i)
      if (!pb.blocks[bi].held[i]) free.column[bi][i] = free.count++;
  return free;
}

FreeParameters free_parameters(ParameterBlocks& pb) {
  FreeParameters free = free_columns(pb);
  free.manifold_of.assign(pb.blocks.size(), nullptr);
  for (std::size_t bi = 0; bi < pb.blocks.size(); ++bi) {
    Block& b = pb.blocks[bi];
    if (b.constant()) continue;
    if (b.num_held() > 0) {
      std::vector<int> fixed;
      for (int i = 0; i < b.size; ++i)
        if (b.held[i]) fixed.push_back(i);
      free.manifolds.push_back(std::make_unique<ceres::SubsetManifold>(b.size, fixed));
      free.manifold_of[bi] = free.manifolds.back().get();
    }
    free.blocks.push_back(b.values.data());
  }
  if (free.count == 0)
    throw std::invalid_argument("every parameter is held (gauge and constant); nothing to optimise. To evaluate "
                                "a model, pass max_iterations=0");
  return free;
}

void add_parameters(ceres::Problem& problem, ParameterBlocks& pb, const FreeParameters& free) {
  for (std::size_t bi = 0; bi < pb.blocks.size(); ++bi) {
    Block& b = pb.blocks[bi];
    double* p = b.values.data();
    problem.AddParameterBlock(p, b.size);
    if (b.constant()) {
      problem.SetParameterBlockConstant(p);
      continue;
    }
    if (free.manifold_of[bi]) problem.SetManifold(p, const_cast<ceres::Manifold*>(free.manifold_of[bi]));
    for (int i = 0; i < b.size; ++i) {
      if (b.held[i] || !std::isfinite(b.bound[i])) continue;
      problem.SetParameterLowerBound(p, i, -b.bound[i]);
      problem.SetParameterUpperBound(p, i, b.bound[i]);
    }
  }
}

std::vector<Group> group_residual_blocks(const ParameterBlocks& pb, const std::vector<ResidualBlock>& residual_blocks) {
  long long total_rows = 0;
  for (const ResidualBlock& rb : residual_blocks) total_rows += rb.cost->num_residuals();
  const int group_rows = static_cast<int>(std::max<long long>(kGroupRows, (total_rows + kMaxGroups - 1) / kMaxGroups));
  std::vector<Group> groups;
  std::size_t next = 0;
  while (next < residual_blocks.size()) {
    // The group's slots: the blocks of its members in order of appearance.
    Group g;
    std::vector<int> slot_of(pb.blocks.size(), -1);
    int rows = 0;
    for (; next < residual_blocks.size() && rows < group_rows; ++next) {
      const ResidualBlock& rb = residual_blocks[next];
      GramMember m{rb.cost.get(), {}};
      for (int bi : rb.blocks) {
        if (slot_of[bi] < 0) {
          slot_of[bi] = static_cast<int>(g.blocks.size());
          g.blocks.push_back(bi);
        }
        m.slots.push_back(slot_of[bi]);
      }
      rows += rb.cost->num_residuals();
      g.members.push_back(std::move(m));
    }
    groups.push_back(std::move(g));
  }
  return groups;
}

GramLayout group_layout(const ParameterBlocks& pb, const FreeParameters& free, const std::vector<int>& blocks) {
  GramLayout layout;
  for (int bi : blocks) {
    const Block& b = pb.blocks[bi];
    layout.sizes.push_back(b.size);
    std::vector<int> column(b.size, -1);
    for (int i = 0; i < b.size; ++i)
      if (free.column[bi][i] >= 0) column[i] = layout.columns++;
    layout.column.push_back(std::move(column));
  }
  return layout;
}

std::vector<const double*> slot_values(const ParameterBlocks& pb, const std::vector<int>& blocks) {
  std::vector<const double*> values;
  for (int bi : blocks) values.push_back(pb.blocks[bi].values.data());
  return values;
}

std::vector<double*> slot_values(ParameterBlocks& pb, const std::vector<int>& blocks) {
  std::vector<double*> values;
  for (int bi : blocks) values.push_back(pb.blocks[bi].values.data());
  return values;
}

void add_group_gram(const GramLayout& layout, const std::vector<int>& blocks, const FreeParameters& free,
                    const NormalEquations& ne, Eigen::MatrixXd& A) {
  std::vector<int> to_free(layout.columns, -1);
  for (std::size_t slot = 0; slot < blocks.size(); ++slot)
    for (int i = 0; i < layout.sizes[slot]; ++i)
      if (const int c = layout.column[slot][i]; c >= 0) to_free[c] = free.column[blocks[slot]][i];
  for (int a = 0; a < layout.columns; ++a)
    for (int b = 0; b < layout.columns; ++b) A(to_free[a], to_free[b]) += ne.A(a, b);
}

std::optional<StartNormalEquations> start_normal_equations(const std::vector<Group>& groups, const ParameterBlocks& pb,
                                                           const FreeParameters& free, int num_threads) {
  if (groups.empty()) return std::nullopt;
  StartNormalEquations start;
  const std::size_t G = groups.size();
  start.layouts.resize(G);
  start.groups.resize(G);
  std::vector<char> ok(G, 0);
  // Groups are independent: `num_threads` threads take them in turn, as Ceres's evaluator does.
  std::atomic<std::size_t> next{0};
  auto work = [&] {
    for (std::size_t k; (k = next.fetch_add(1)) < G;) {
      start.layouts[k] = group_layout(pb, free, groups[k].blocks);
      ok[k] = accumulate_normal_equations(start.layouts[k], groups[k].members, slot_values(pb, groups[k].blocks).data(),
                                          nullptr, &start.groups[k]);
    }
  };
  std::vector<std::thread> threads;
  for (int t = 1; t < std::min<int>(num_threads, static_cast<int>(G)); ++t) threads.emplace_back(work);
  work();
  for (std::thread& t : threads) t.join();
  if (std::find(ok.begin(), ok.end(), 0) != ok.end()) return std::nullopt;
  start.A = Eigen::MatrixXd::Zero(free.count, free.count);
  for (std::size_t k = 0; k < G; ++k) add_group_gram(start.layouts[k], groups[k].blocks, free, start.groups[k], start.A);
  return start;
}

void add_groups(ceres::Problem& problem, ParameterBlocks& pb, const FreeParameters& free, std::vector<Group>& groups,
                const std::optional<StartNormalEquations>& start) {
  for (std::size_t k = 0; k < groups.size(); ++k) {
    Group& g = groups[k];
    GramLayout layout = group_layout(pb, free, g.blocks);
    std::optional<NormalEquations> seed;
    if (start) {
      // Each solver column is a component that was free at the start too: pick its rows.
      const GramLayout& before = start->layouts[k];
      std::vector<int> pick(layout.columns);
      for (std::size_t slot = 0; slot < g.blocks.size(); ++slot)
        for (int i = 0; i < layout.sizes[slot]; ++i)
          if (const int c = layout.column[slot][i]; c >= 0) pick[c] = before.column[slot][i];
      const NormalEquations& all = start->groups[k];
      seed = NormalEquations{all.A(pick, pick), all.b(pick), all.c};
    }
    g.cost = std::make_unique<NormalEquationsCost>(std::move(layout), std::move(g.members));
    const std::vector<double*> values = slot_values(pb, g.blocks);
    if (seed) g.cost->seed(values.data(), *seed);
    problem.AddResidualBlock(g.cost.get(), nullptr, values);
  }
}

void add_point_blocks(ceres::Problem& problem, ParameterBlocks& pb, const std::vector<ResidualBlock>& residual_blocks,
                      ceres::LossFunction* loss) {
  for (const ResidualBlock& rb : residual_blocks) problem.AddResidualBlock(rb.cost.get(), loss, slot_values(pb, rb.blocks));
}

}  // namespace rtsceres::refinement
