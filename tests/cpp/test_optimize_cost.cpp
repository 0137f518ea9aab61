// Refinement (paper Sec. 4.3): the cost functions against ceres::GradientChecker and the forward
// kinematics.
#include "optimize_test_support.hpp"

#include <algorithm>

#include "refinement/normal_equations.hpp"

namespace {

// ---------------------------------------------------------------------------------------------
// SO(3) helpers
// ---------------------------------------------------------------------------------------------

TEST(So3, ExpAndRightJacobianMatchNumericDerivatives) {
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, 1.0);
  for (double scale : {0.0, 1e-9, 5e-4, 2e-3, 0.3, 2.5}) {
    const Vec3 w = scale * Vec3(n(rng), n(rng), n(rng)).normalized();
    const Mat3 R = so3_exp(w);
    EXPECT_NEAR((R.transpose() * R - Mat3::Identity()).norm(), 0.0, kSo3RoundOff);
    EXPECT_NEAR(R.determinant(), 1.0, kSo3RoundOff);
    if (scale > 0) {
      EXPECT_NEAR((R * w - w).norm(), 0.0, kSo3RoundOff * (1 + scale)) << "w is the axis";
    }
    // Exp(w + h e_i) = Exp(w) Exp(h J_r e_i): compare the body-frame increment numerically.
    const Mat3 Jr = so3_right_jacobian(w);
    const double h = 1e-6;
    for (int i = 0; i < 3; ++i) {
      const Mat3 D = R.transpose() * (so3_exp(w + h * Vec3::Unit(i)) - so3_exp(w - h * Vec3::Unit(i))) / (2 * h);
      const Vec3 numeric(D(2, 1), D(0, 2), D(1, 0));
      EXPECT_NEAR((numeric - Jr.col(i)).norm(), 0.0, 1e-9) << "scale " << scale << " column " << i;
    }
  }
  // Rodrigues against Eigen's AngleAxis on both sides of the series threshold.
  for (double angle : {9.99e-4, 1.001e-3, 1.0}) {
    const Vec3 axis = Vec3(1, -2, 0.5).normalized();
    EXPECT_NEAR((so3_exp(angle * axis) - Eigen::AngleAxisd(angle, axis).toRotationMatrix()).norm(), 0.0, kSo3RoundOff);
  }
}

// ---------------------------------------------------------------------------------------------
// Cost functions
// ---------------------------------------------------------------------------------------------

/// Parameter blocks of a random model as optimize() lays them out, and the matching block.
struct BlockFixture {
  std::vector<std::vector<double>> values;
  PositionBlock block;
  std::vector<const double*> pointers() const {
    std::vector<const double*> p;
    for (const auto& v : values) p.push_back(v.data());
    return p;
  }
};

BlockFixture random_block(std::mt19937& rng, Rotations mode, int num_tools, int num_points) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  BlockFixture f;
  f.block.rotations = mode;
  f.block.controls = {kPi * u(rng), kPi * u(rng)};
  f.block.num_tools = num_tools;
  auto rotation = [&](RotationChart* chart) {
    if (mode == Rotations::kEuler) {
      // Stay clear of the gimbal lock, where finite differences in Euler angles lose precision.
      f.values.push_back({kPi * u(rng), 1.2 * u(rng), kPi * u(rng)});
      return;
    }
    chart->origin = so3_exp(3.0 * Vec3(u(rng), u(rng), u(rng)));
    chart->basis = Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized().toRotationMatrix();
    chart->dim = u(rng) > 0.0 ? 3 : 2;
    f.values.push_back({0.3 * u(rng), 0.3 * u(rng)});  // away from omega = 0: tests J_r
    if (chart->dim == 3) f.values.back().push_back(0.3 * u(rng));
  };
  auto translation = [&] { f.values.push_back({0.01 * u(rng), 0.01 * u(rng), 0.01 * u(rng)}); };
  rotation(&f.block.base_chart);
  translation();
  for (int k = 0; k < 2; ++k) {
    f.values.push_back({0.01 * u(rng), 3 * u(rng)});  // (d, gamma_offset)
    f.values.push_back({0.01 * u(rng), 3 * u(rng)});  // (a, alpha)
  }
  f.block.tool_charts.resize(num_tools);
  for (int t = 0; t < num_tools; ++t) {
    rotation(&f.block.tool_charts[t]);
    translation();
  }
  for (int j = 0; j < num_points; ++j) {
    PointObservation p;
    p.tool = j % num_tools;
    p.local = Vec3(0.1 * u(rng), 0.1 * u(rng), 1.0 + u(rng));
    p.measured = Vec3(u(rng), u(rng), u(rng));
    p.sqrt_weight = 0.5 + 0.5 * (u(rng) + 1.0);
    f.block.points.push_back(p);
  }
  return f;
}

void expect_gradients_match(const ceres::CostFunction& cost, const BlockFixture& f, const std::string& what,
                            double precision = kGradientRelativePrecision) {
  ceres::NumericDiffOptions nd;
  nd.ridders_relative_initial_step_size = 1e-3;
  const std::vector<const ceres::Manifold*>* euclidean = nullptr;
  const ceres::GradientChecker checker(&cost, euclidean, nd);
  ceres::GradientChecker::ProbeResults results;
  const std::vector<const double*> p = f.pointers();
  EXPECT_TRUE(checker.Probe(p.data(), precision, &results)) << what << "\n" << results.error_log;
}

TEST(PositionCost, AnalyticJacobiansPassGradientChecker) {
  std::mt19937 rng(11);
  for (Rotations mode : {Rotations::kManifold, Rotations::kEuler})
    for (int tools : {1, 2, 3})
      for (int trial = 0; trial < 4; ++trial) {
        const BlockFixture f = random_block(rng, mode, tools, 1 + 2 * trial);
        const PositionCost cost(f.block);
        expect_gradients_match(cost, f, std::string(mode == Rotations::kEuler ? "euler" : "manifold") + ", " +
                                            std::to_string(tools) + " tools, trial " + std::to_string(trial));
      }
}

TEST(PositionCost, AutomaticJacobiansPassGradientCheckerAndMatchAnalytic) {
  std::mt19937 rng(12);
  for (Rotations mode : {Rotations::kManifold, Rotations::kEuler})
    for (int trial = 0; trial < 4; ++trial) {
      const BlockFixture f = random_block(rng, mode, 2, 5);
      const auto automatic = make_position_cost(f.block, Derivatives::kAutomatic);
      const auto analytic = make_position_cost(f.block, Derivatives::kAnalytic);
      expect_gradients_match(*automatic, f, "automatic, trial " + std::to_string(trial));
      const int m = analytic->num_residuals();
      ASSERT_EQ(m, automatic->num_residuals());
      const auto sizes = analytic->parameter_block_sizes();
      ASSERT_EQ(sizes, automatic->parameter_block_sizes());
      std::vector<double> ra(m), rb(m);
      std::vector<std::vector<double>> ja, jb;
      std::vector<double*> pa, pb;
      for (int s : sizes) {
        ja.emplace_back(m * s);
        jb.emplace_back(m * s);
      }
      for (std::size_t b = 0; b < sizes.size(); ++b) {
        pa.push_back(ja[b].data());
        pb.push_back(jb[b].data());
      }
      const std::vector<const double*> p = f.pointers();
      ASSERT_TRUE(analytic->Evaluate(p.data(), ra.data(), pa.data()));
      ASSERT_TRUE(automatic->Evaluate(p.data(), rb.data(), pb.data()));
      for (int i = 0; i < m; ++i) EXPECT_NEAR(ra[i], rb[i], kJacobianRoundOff);
      for (std::size_t b = 0; b < sizes.size(); ++b)
        for (std::size_t i = 0; i < ja[b].size(); ++i) EXPECT_NEAR(ja[b][i], jb[b][i], kJacobianRoundOff) << b;
    }
}

/// `f` with the sensor blocks of SensorLayout: encoder harmonics on both joints, EDM scale and
/// cyclic error, lens distortion on every tool; its points become a mix of tool points, EDM
/// readings and pixels. Magnitudes are larger than real ones (milliradians, 50 ppm, k ~ 0.1) so
/// that every derivative is well above the finite differences' noise, yet inside the slope bound.
void add_random_sensors(std::mt19937& rng, BlockFixture& f) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  SensorLayout& S = f.block.sensors;
  S.encoder_harmonics = {{1, 2}, {1, 3}};
  for (const auto& joint : S.encoder_harmonics)
    for (std::size_t i = 0; i < joint.size(); ++i) f.values.push_back({1e-3 * u(rng), 1e-3 * u(rng)});
  S.edm = true;
  S.cyclic_wavelength = 1.5;
  f.values.push_back({50.0 * u(rng)});
  f.values.push_back({1e-3 * u(rng), 1e-3 * u(rng)});
  S.distortion.assign(f.block.num_tools, 1);
  for (int t = 0; t < f.block.num_tools; ++t) {
    f.values.push_back({0.1 * u(rng), 0.05 * u(rng), 0.02 * u(rng)});
    f.values.push_back({0.01 * u(rng), 0.01 * u(rng)});
  }
  for (std::size_t j = 0; j < f.block.points.size(); ++j) {
    PointObservation& p = f.block.points[j];
    if (j % 3 == 1) {
      p.source = PointSource::kEdmReading;
      p.distance = 2.0 + 1.5 * u(rng);
    } else if (j % 3 == 2) {
      p.source = PointSource::kPixel;
      p.normalized = Eigen::Vector2d(0.3 * u(rng), 0.3 * u(rng));
      p.distance = 2.0 + u(rng);
    }
  }
}

TEST(PositionCost, SensorTermJacobiansPassGradientCheckerAnalyticAndAutomatic) {
  std::mt19937 rng(13);
  for (Rotations mode : {Rotations::kManifold, Rotations::kEuler})
    for (int trial = 0; trial < 4; ++trial) {
      BlockFixture f = random_block(rng, mode, 1 + trial % 2, 6);
      add_random_sensors(rng, f);
      const auto analytic = make_position_cost(f.block, Derivatives::kAnalytic);
      const auto automatic = make_position_cost(f.block, Derivatives::kAutomatic);
      expect_gradients_match(*analytic, f, "analytic with sensors, trial " + std::to_string(trial),
                             kSensorGradientRelativePrecision);
      expect_gradients_match(*automatic, f, "automatic with sensors, trial " + std::to_string(trial),
                             kSensorGradientRelativePrecision);
    }
}

TEST(PositionCost, SensorTermsAtZeroAreTheRigidCost) {
  // With every sensor coefficient zero, EDM readings and pixels are the tool points (0, 0, d) and
  // d [x, y, 1] / |[x, y, 1]|: the residuals equal those of the plain cost on those points.
  std::mt19937 rng(14);
  BlockFixture f = random_block(rng, Rotations::kManifold, 2, 6);
  const BlockFixture rigid = f;
  add_random_sensors(rng, f);
  for (std::size_t b = rigid.values.size(); b < f.values.size(); ++b) std::fill(f.values[b].begin(), f.values[b].end(), 0.0);
  BlockFixture plain = rigid;
  for (std::size_t j = 0; j < f.block.points.size(); ++j) {
    const PointObservation& p = f.block.points[j];
    if (p.source == PointSource::kEdmReading) plain.block.points[j].local = Vec3(0.0, 0.0, p.distance);
    if (p.source == PointSource::kPixel)
      plain.block.points[j].local = p.distance * Vec3(p.normalized.x(), p.normalized.y(), 1.0).normalized();
  }
  const PositionCost with_sensors(f.block), without(plain.block);
  const int m = with_sensors.num_residuals();
  std::vector<double> ra(m), rb(m);
  ASSERT_TRUE(with_sensors.Evaluate(f.pointers().data(), ra.data(), nullptr));
  ASSERT_TRUE(without.Evaluate(plain.pointers().data(), rb.data(), nullptr));
  for (int i = 0; i < m; ++i) EXPECT_NEAR(ra[i], rb[i], kJacobianRoundOff) << i;
}

TEST(WhitenedCost, IsTheMatrixTimesResidualsAndJacobiansAndPassesGradientChecker) {
  std::mt19937 rng(14);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int trial = 0; trial < 4; ++trial) {
    const BlockFixture f = random_block(rng, Rotations::kManifold, 2, 4);
    const int m = 12;
    Eigen::MatrixXd S(m, m);
    for (int i = 0; i < m; ++i)
      for (int k = 0; k < m; ++k) S(i, k) = n(rng);
    const auto inner = make_position_cost(f.block, Derivatives::kAnalytic);
    const auto white = whiten(make_position_cost(f.block, Derivatives::kAnalytic), S);
    expect_gradients_match(*white, f, "whitened, trial " + std::to_string(trial));
    const auto sizes = inner->parameter_block_sizes();
    ASSERT_EQ(sizes, white->parameter_block_sizes());
    ASSERT_EQ(white->num_residuals(), m);
    Eigen::VectorXd ra(m), rb(m);
    using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    std::vector<RowMajor> ja, jb;
    std::vector<double*> pa, pb;
    for (int s : sizes) {
      ja.emplace_back(m, s);
      jb.emplace_back(m, s);
    }
    for (std::size_t b = 0; b < sizes.size(); ++b) {
      pa.push_back(ja[b].data());
      pb.push_back(b % 2 ? nullptr : jb[b].data());  // Ceres may ask for some Jacobians only
    }
    const std::vector<const double*> p = f.pointers();
    ASSERT_TRUE(inner->Evaluate(p.data(), ra.data(), pa.data()));
    ASSERT_TRUE(white->Evaluate(p.data(), rb.data(), pb.data()));
    EXPECT_LT((rb - S * ra).cwiseAbs().maxCoeff(), kJacobianRoundOff);
    for (std::size_t b = 0; b < sizes.size(); b += 2)
      EXPECT_LT((jb[b] - S * ja[b]).cwiseAbs().maxCoeff(), kJacobianRoundOff) << b;
    ASSERT_TRUE(white->Evaluate(p.data(), rb.data(), nullptr));
    EXPECT_LT((rb - S * ra).cwiseAbs().maxCoeff(), kJacobianRoundOff);
  }
  std::mt19937 rng2(15);
  const BlockFixture f = random_block(rng2, Rotations::kManifold, 1, 2);
  EXPECT_THROW(whiten(make_position_cost(f.block, Derivatives::kAnalytic), Eigen::MatrixXd::Identity(5, 5)),
               std::invalid_argument);
}

TEST(PositionCost, ResidualsAreTheForwardKinematics) {
  std::mt19937 rng(13);
  const KinematicModel truth = instrument(rng);
  // Blocks at the truth (omega = 0 on charts at the true rotations) give zero residuals.
  const Protocol protocol(truth.camera("cam"));
  const std::vector<Observation> obs = observe(truth, {{0.3, 1.1}}, protocol);
  PositionBlock block;
  block.controls = {0.3, 1.1};
  block.base_chart.origin = truth.base.topLeftCorner<3, 3>();
  block.num_tools = 2;
  block.tool_charts = {RotationChart{truth.tools.at("cam").topLeftCorner<3, 3>(), Mat3::Identity()},
                       RotationChart{truth.tools.at("edm").topLeftCorner<3, 3>(), Mat3::Identity()}};
  for (const Observation& o : obs) block.points.push_back({o.tool == "cam" ? 0 : 1, o.local, o.measured, 1.0});
  std::vector<std::vector<double>> v = {{0, 0, 0}, {truth.base(0, 3), truth.base(1, 3), truth.base(2, 3)}};
  for (const DHJoint& j : truth.joints) {
    v.push_back({j.d, j.gamma_offset});
    v.push_back({j.a, j.alpha});
  }
  for (const char* t : {"cam", "edm"}) {
    v.push_back({0, 0, 0});
    const Eigen::Matrix4d& T = truth.tools.at(t);
    v.push_back({T(0, 3), T(1, 3), T(2, 3)});
  }
  std::vector<const double*> p;
  for (const auto& x : v) p.push_back(x.data());
  const PositionCost cost(block);
  std::vector<double> r(cost.num_residuals());
  ASSERT_TRUE(cost.Evaluate(p.data(), r.data(), nullptr));
  for (double x : r) EXPECT_NEAR(x, 0.0, 1e-15);
}


// Sums of a few hundred products in another order than Eigen's (and with FMA contraction in the
// AVX2 Gram update): a few hundred roundings, relative to the largest entry.
constexpr double kGramRoundOff = 1e-13;
using RowMajorMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

TEST(PositionCost, NormalEquationsOfItsRowsLeaveOutOnlyTheBlocksAPointDoesNotSee) {
  // accumulate_normal_equations takes each point's rows in the columns it sees
  // (PositionCost::point_sees): against J^T J of the whole Jacobian. 1 to 9 tools with tool
  // points, EDM readings and pixels give 3 to 27 column patterns (beyond 8 they share one of
  // every column); a whitened member (not a PositionCost) is taken whole; one column is held.
  std::mt19937 rng(15);
  for (int tools : {1, 2, 9}) {
    BlockFixture f = random_block(rng, Rotations::kManifold, tools, 4 * tools + 5);
    add_random_sensors(rng, f);
    std::vector<std::unique_ptr<ceres::CostFunction>> costs;
    costs.push_back(make_position_cost(f.block, Derivatives::kAnalytic));
    PositionBlock other = f.block;  // another position of the same blocks
    other.controls = {0.3, -1.1};
    costs.push_back(make_position_cost(other, Derivatives::kAnalytic));
    const int m = costs[0]->num_residuals();
    Eigen::MatrixXd S = Eigen::MatrixXd::Identity(m, m);
    S(m - 1, 0) = 0.5;
    costs.push_back(whiten(make_position_cost(f.block, Derivatives::kAnalytic), S));
    costs.push_back(make_position_cost(f.block, Derivatives::kAnalytic));  // after the whitened one

    const std::vector<int32_t> sizes = costs[0]->parameter_block_sizes();
    GramLayout layout;
    layout.sizes = sizes;
    std::vector<int> slots;
    for (std::size_t k = 0; k < sizes.size(); ++k) {
      slots.push_back(static_cast<int>(k));
      std::vector<int> column;
      for (int i = 0; i < sizes[k]; ++i) column.push_back(k == 1 && i == 2 ? -1 : layout.columns++);  // base tz held
      layout.column.push_back(column);
    }
    std::vector<GramMember> members;
    for (const auto& cost : costs) members.push_back({cost.get(), slots});
    const std::vector<const double*> parameters = f.pointers();

    // The reference: every member's full Jacobian in the layout's columns.
    const int n = layout.columns;
    Eigen::MatrixXd J = Eigen::MatrixXd::Zero(m * static_cast<int>(costs.size()), n);
    Eigen::VectorXd r(J.rows());
    for (std::size_t k = 0; k < costs.size(); ++k) {
      std::vector<RowMajorMatrix> jac;
      std::vector<double*> jac_ptr;
      for (int size : sizes) jac.emplace_back(m, size);
      for (RowMajorMatrix& b : jac) jac_ptr.push_back(b.data());
      Eigen::VectorXd res(m);
      ASSERT_TRUE(costs[k]->Evaluate(parameters.data(), res.data(), jac_ptr.data()));
      r.segment(m * k, m) = res;
      for (std::size_t b = 0; b < sizes.size(); ++b)
        for (int i = 0; i < sizes[b]; ++i)
          if (const int c = layout.column[b][i]; c >= 0) J.block(m * k, c, m, 1) = jac[b].col(i);
    }
    const Eigen::MatrixXd A = J.transpose() * J;
    const Eigen::VectorXd b = J.transpose() * r;

    NormalEquations ne;
    ASSERT_TRUE(accumulate_normal_equations(layout, members, parameters.data(), nullptr, &ne));
    const double scale = A.cwiseAbs().maxCoeff();
    EXPECT_LT((ne.A - A).cwiseAbs().maxCoeff(), kGramRoundOff * scale) << tools << " tools";
    EXPECT_LT((ne.b - b).cwiseAbs().maxCoeff(), kGramRoundOff * std::sqrt(scale * r.squaredNorm())) << tools << " tools";
    EXPECT_NEAR(ne.c, r.squaredNorm(), kGramRoundOff * r.squaredNorm()) << tools << " tools";
  }
}

}  // namespace

namespace {

// The products from the moments of a position's points (AddGram) against those of its rows: per
// entry, relative to the Cauchy-Schwarz bound sqrt(A_ii A_jj) of that entry (which a sum of products
// of rows is rounded to), so that the small columns (ppm of EDM scale, encoder harmonics) are held
// to their own scale: a few dozen roundings of terms of about that size (the moments of the points
// from their tool's origin, not of the points themselves, so survey coordinates cost no digits).
constexpr double kMomentRoundOff = 1e-12;
// Far from the origin the rows' lever arms p - o are differences of coordinates of magnitude |t|,
// rounded by eps |t| in the reference as in the moments: relative to a lever arm of this length
// (metres), the round-off above grows by |t| / kLeverArm. (Moments of the points themselves rather
// than from their tool's origin would be off by eps |t|^2 / kLeverArm^2, ~3e-7 at 36 km.)
constexpr double kLeverArm = 1.0;

TEST(PositionCost, AddGramIsTheGramMatrixOfItsRows) {
  std::mt19937 rng(16);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int trial = 0;
  for (Rotations mode : {Rotations::kManifold, Rotations::kEuler})
    for (int tools : {1, 2, 3})
      for (bool far : {false, true})
        for (bool cyclic : {true, false}) {
          const std::string what = "trial " + std::to_string(trial++);
          BlockFixture f = random_block(rng, mode, tools, 5 * tools + 4);
          add_random_sensors(rng, f);
          if (!cyclic) {  // the EDM without its cyclic block (after the scale)
            const int J = 2, T = f.block.num_tools;
            const std::size_t scale_block = 2 + 2 * J + 2 * T + 4;
            f.values.erase(f.values.begin() + static_cast<long>(scale_block) + 1);
            f.block.sensors.cyclic_wavelength = 0.0;
          }
          if (far) {  // survey coordinates: the instrument 10 km from the origin, the points near it
            f.values[1] = {1.2e4, -3.4e4, 250.0};
            const auto cost = make_position_cost(f.block, Derivatives::kAnalytic);
            std::vector<double> r(cost->num_residuals());
            ASSERT_TRUE(cost->Evaluate(f.pointers().data(), r.data(), nullptr));
            for (std::size_t j = 0; j < f.block.points.size(); ++j) {
              PointObservation& p = f.block.points[j];
              p.measured += Eigen::Map<const Vec3>(&r[3 * j]) / p.sqrt_weight + 1e-3 * Vec3(u(rng), u(rng), u(rng));
            }
          }
          const auto cost = make_position_cost(f.block, Derivatives::kAnalytic);
          const auto* position = dynamic_cast<const PositionCost*>(cost.get());
          ASSERT_NE(position, nullptr);
          const std::vector<int32_t> sizes = cost->parameter_block_sizes();
          ASSERT_EQ(sizes.size(), f.values.size()) << what;

          // Gram columns in a shuffled order, about one component in five held, one block wholly.
          std::vector<std::vector<int>> column(sizes.size());
          int n = 0;
          const std::size_t none = 1 + rng() % (sizes.size() - 1);
          for (std::size_t k = 0; k < sizes.size(); ++k)
            for (int i = 0; i < sizes[k]; ++i) column[k].push_back(k != none && rng() % 5 != 0 ? n++ : -1);
          std::vector<int> order(n);
          for (int c = 0; c < n; ++c) order[c] = c;
          std::shuffle(order.begin(), order.end(), rng);
          std::vector<const int*> column_ptr;
          for (std::vector<int>& c : column) {
            for (int& x : c)
              if (x >= 0) x = order[x];
            column_ptr.push_back(std::any_of(c.begin(), c.end(), [](int x) { return x >= 0; }) ? c.data() : nullptr);
          }

          // The reference: the rows and their products.
          const int m = cost->num_residuals();
          std::vector<RowMajorMatrix> jac;
          std::vector<double*> jac_ptr;
          for (int size : sizes) jac.emplace_back(m, size);
          for (RowMajorMatrix& b : jac) jac_ptr.push_back(b.data());
          Eigen::VectorXd r(m);
          ASSERT_TRUE(cost->Evaluate(f.pointers().data(), r.data(), jac_ptr.data()));
          Eigen::MatrixXd Jm = Eigen::MatrixXd::Zero(m, n);
          for (std::size_t k = 0; k < sizes.size(); ++k)
            for (int i = 0; i < sizes[k]; ++i)
              if (const int c = column[k][i]; c >= 0) Jm.col(c) = jac[k].col(i);
          const Eigen::MatrixXd A = Jm.transpose() * Jm;
          const Eigen::VectorXd b = Jm.transpose() * r;

          const double tol = kMomentRoundOff * std::max(1.0, Eigen::Map<const Vec3>(f.values[1].data()).norm() / kLeverArm);
          const int width = n + 1;
          std::vector<double> G(static_cast<std::size_t>(width) * width, 0.0);
          G[1] = 7.0;  // the strict upper triangle is left alone
          ASSERT_TRUE(position->AddGram(f.pointers().data(), column_ptr.data(), width, G.data())) << what;
          EXPECT_EQ(G[1], 7.0) << what;
          const double c = r.squaredNorm();
          for (int i = 0; i < n; ++i) {
            for (int j = 0; j <= i; ++j)
              EXPECT_NEAR(G[i * width + j], A(i, j), tol * std::sqrt(A(i, i) * A(j, j)))
                  << what << " A(" << i << ", " << j << ")";
            EXPECT_NEAR(G[n * width + i], b(i), tol * std::sqrt(A(i, i) * c)) << what << " b(" << i << ")";
          }
          EXPECT_NEAR(G[n * width + n], c, tol * c) << what;
        }
}

}  // namespace
