// control/dynamics: internal consistency and finite differences on COMAN (and a small robot with
// every joint type), zero heap allocations, status handling.

#include "control/dynamics.hpp"
#include "control/model.hpp"
#include "tests/support/alloc_counter.hpp"
#include "tests/support/paths.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include <random>
#include <string>

namespace comand::control {
namespace {

std::filesystem::path coman_urdf() {
  const auto project = test::source_dir() / "config" / "robots" / "coman" / "coman.urdf";
  return std::filesystem::exists(project) ? project : test::reference_dir() / "coman" / "coman.urdf";
}

void random_state(const Model& model, std::mt19937& rng, Eigen::VectorXd& q, Eigen::VectorXd& v) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> n(0.0, 1.0);
  q.resize(model.nq());
  v.resize(model.nv());
  for (int k = 0; k < 3; ++k) q(k) = u(rng);
  const Eigen::Vector4d quat(n(rng), n(rng), n(rng), n(rng));
  q.segment<4>(3) = quat.normalized();
  for (int j = 0; j < model.num_joints(); ++j) q(7 + j) = 1.5 * u(rng);
  for (int k = 0; k < model.nv(); ++k) v(k) = 2.0 * u(rng);
}

Eigen::VectorXd integrated(const Model& model, const Eigen::VectorXd& q, const Eigen::VectorXd& v, double dt) {
  Eigen::VectorXd out(model.nq());
  EXPECT_EQ(integrate(model, q, v, dt, out), DynamicsStatus::ok);
  return out;
}

class DynamicsTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    const std::filesystem::path p = GetParam() == "coman" ? coman_urdf()
                                                           : test::source_dir() / "tests" / "data" / "urdf" / "mixed_joints.urdf";
    COMAND_REQUIRE_PATH(p);
    model_ = std::make_unique<Model>(Model::from_urdf_file(p));
    data_ = std::make_unique<Data>(*model_);
  }
  const Model& model() const { return *model_; }
  Data& data() { return *data_; }

  std::unique_ptr<Model> model_;
  std::unique_ptr<Data> data_;
  std::mt19937 rng_{12345};
};

// Frame Jacobian columns against central differences of the frame placement along q ⊕ ε e_k.
TEST_P(DynamicsTest, FrameJacobianMatchesDifferentiatedKinematics) {
  Eigen::VectorXd q;
  Eigen::VectorXd v;
  const int nv = model().nv();
  Matrix6X j(6, nv);
  Matrix6X j_local(6, nv);
  Data plus(model());
  Data minus(model());
  const double eps = 1e-6;
  double worst = 0.0;
  for (int s = 0; s < 10; ++s) {
    random_state(model(), rng_, q, v);
    ASSERT_EQ(forward_kinematics(model(), data(), q), DynamicsStatus::ok);
    for (int f = 0; f < model().num_frames(); f += 3) {
      ASSERT_EQ(frame_jacobian(model(), data(), f, ReferenceFrame::local_world_aligned, j), DynamicsStatus::ok);
      ASSERT_EQ(frame_jacobian(model(), data(), f, ReferenceFrame::local, j_local), DynamicsStatus::ok);
      const Matrix3& r = data().frame_placement(f).rotation;
      EXPECT_LT((j_local.topRows<3>() - r.transpose() * j.topRows<3>()).cwiseAbs().maxCoeff(), 1e-14);
      EXPECT_LT((j_local.bottomRows<3>() - r.transpose() * j.bottomRows<3>()).cwiseAbs().maxCoeff(), 1e-14);
      for (int k = 0; k < nv; ++k) {
        const Eigen::VectorXd e = Eigen::VectorXd::Unit(nv, k);
        ASSERT_EQ(forward_kinematics(model(), plus, integrated(model(), q, e, eps)), DynamicsStatus::ok);
        ASSERT_EQ(forward_kinematics(model(), minus, integrated(model(), q, e, -eps)), DynamicsStatus::ok);
        const Se3& a = plus.frame_placement(f);
        const Se3& b = minus.frame_placement(f);
        Vector6 fd;
        fd.head<3>() = (a.translation - b.translation) / (2 * eps);
        fd.tail<3>() = log3(a.rotation * b.rotation.transpose()) / (2 * eps);  // world angular velocity
        worst = std::max(worst, (fd - j.col(k)).cwiseAbs().maxCoeff());
      }
    }
  }
  std::cout << "frame Jacobian vs finite differences: worst " << worst << "\n";
  EXPECT_LT(worst, 1e-8);
}

// J v equals frame_velocity; J̇q̇ equals d/dt (J v) along q(t) = q ⊕ v t (q̈ = 0).
TEST_P(DynamicsTest, JdotQdotMatchesNumericalDerivative) {
  Eigen::VectorXd q;
  Eigen::VectorXd v;
  const int nv = model().nv();
  Matrix6X jp(6, nv);
  Matrix6X jm(6, nv);
  Matrix6X j(6, nv);
  Data plus(model());
  Data minus(model());
  const double eps = 1e-5;
  double worst = 0.0;
  double worst_velocity = 0.0;
  for (int s = 0; s < 20; ++s) {
    random_state(model(), rng_, q, v);
    ASSERT_EQ(forward_kinematics(model(), data(), q, v), DynamicsStatus::ok);
    ASSERT_EQ(forward_kinematics(model(), plus, integrated(model(), q, v, eps)), DynamicsStatus::ok);
    ASSERT_EQ(forward_kinematics(model(), minus, integrated(model(), q, v, -eps)), DynamicsStatus::ok);
    for (int f = 0; f < model().num_frames(); ++f) {
      ASSERT_EQ(frame_jacobian(model(), data(), f, ReferenceFrame::local_world_aligned, j), DynamicsStatus::ok);
      ASSERT_EQ(frame_jacobian(model(), plus, f, ReferenceFrame::local_world_aligned, jp), DynamicsStatus::ok);
      ASSERT_EQ(frame_jacobian(model(), minus, f, ReferenceFrame::local_world_aligned, jm), DynamicsStatus::ok);
      Vector6 vel;
      ASSERT_EQ(frame_velocity(model(), data(), f, ReferenceFrame::local_world_aligned, vel), DynamicsStatus::ok);
      worst_velocity = std::max(worst_velocity, (vel - j * v).cwiseAbs().maxCoeff());
      Vector6 vel_local;
      ASSERT_EQ(frame_velocity(model(), data(), f, ReferenceFrame::local, vel_local), DynamicsStatus::ok);
      const Matrix3& r = data().frame_placement(f).rotation;
      worst_velocity = std::max(worst_velocity, (vel_local.head<3>() - r.transpose() * vel.head<3>()).cwiseAbs().maxCoeff());
      Vector6 jdot_qdot;
      ASSERT_EQ(frame_jdot_qdot(model(), data(), f, jdot_qdot), DynamicsStatus::ok);
      const Vector6 fd = (jp * v - jm * v) / (2 * eps);
      worst = std::max(worst, (fd - jdot_qdot).cwiseAbs().maxCoeff() / std::max(1.0, fd.cwiseAbs().maxCoeff()));
    }
  }
  std::cout << "J̇q̇ vs finite differences: worst relative " << worst << "; frame velocity vs J v: " << worst_velocity << "\n";
  EXPECT_LT(worst, 1e-7);
  EXPECT_LT(worst_velocity, 1e-12);
}

TEST_P(DynamicsTest, MassMatrixIsSymmetricPositiveDefiniteAndMatchesRnea) {
  Eigen::VectorXd q;
  Eigen::VectorXd v;
  const int nv = model().nv();
  Data other(model());
  double worst_rnea = 0.0;
  double min_eig = 1e300;
  for (int s = 0; s < 50; ++s) {
    random_state(model(), rng_, q, v);
    ASSERT_EQ(crba(model(), data(), q), DynamicsStatus::ok);
    const Eigen::MatrixXd& m = data().mass_matrix();
    EXPECT_EQ((m - m.transpose()).cwiseAbs().maxCoeff(), 0.0);
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(m);
    min_eig = std::min(min_eig, eig.eigenvalues().minCoeff());
    EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0);
    // rnea(q, v, a) = M a + h for random a.
    Eigen::VectorXd a(nv);
    for (int k = 0; k < nv; ++k) a(k) = std::uniform_real_distribution<double>(-3, 3)(rng_);
    ASSERT_EQ(nonlinear_effects(model(), other, q, v), DynamicsStatus::ok);
    ASSERT_EQ(rnea(model(), other, q, v, a), DynamicsStatus::ok);
    const Eigen::VectorXd expected = m * a + other.nonlinear_effects();
    worst_rnea = std::max(worst_rnea, (other.tau() - expected).cwiseAbs().maxCoeff() / expected.cwiseAbs().maxCoeff());
  }
  std::cout << "M a + h vs RNEA: worst relative " << worst_rnea << "; smallest eigenvalue of M " << min_eig << "\n";
  EXPECT_LT(worst_rnea, 1e-12);
}

// Passivity: vᵀ (Ṁ − 2 C) v = 0, i.e. vᵀ Ṁ v = 2 vᵀ (h − g), with Ṁ by central differences.
TEST_P(DynamicsTest, EnergyConsistency) {
  Eigen::VectorXd q;
  Eigen::VectorXd v;
  Data plus(model());
  Data minus(model());
  const double eps = 1e-5;  // balances truncation (eps^2) and round-off (1/eps)
  double worst = 0.0;
  for (int s = 0; s < 30; ++s) {
    random_state(model(), rng_, q, v);
    ASSERT_EQ(crba(model(), plus, integrated(model(), q, v, eps)), DynamicsStatus::ok);
    ASSERT_EQ(crba(model(), minus, integrated(model(), q, v, -eps)), DynamicsStatus::ok);
    const Eigen::MatrixXd m_dot = (plus.mass_matrix() - minus.mass_matrix()) / (2 * eps);
    ASSERT_EQ(nonlinear_effects(model(), data(), q, v), DynamicsStatus::ok);
    const Eigen::VectorXd h = data().nonlinear_effects();
    ASSERT_EQ(generalized_gravity(model(), data(), q), DynamicsStatus::ok);
    const double lhs = v.dot(m_dot * v);
    const double rhs = 2.0 * v.dot(h - data().generalized_gravity());
    worst = std::max(worst, std::abs(lhs - rhs) / std::max(1.0, std::abs(rhs)));
  }
  std::cout << "energy consistency vᵀṀv vs 2vᵀCv: worst relative " << worst << "\n";
  EXPECT_LT(worst, 1e-7);
}

// CoM J̇q̇ against the central difference of J_com v along q ⊕ ±εv.
TEST_P(DynamicsTest, ComJdotQdotMatchesNumericalDerivative) {
  Eigen::VectorXd q;
  Eigen::VectorXd v;
  Data plus(model());
  Data minus(model());
  const double eps = 1e-5;
  double worst = 0.0;
  for (int s = 0; s < 20; ++s) {
    random_state(model(), rng_, q, v);
    ASSERT_EQ(forward_kinematics(model(), data(), q, v), DynamicsStatus::ok);
    Vector3 bias;
    ASSERT_EQ(com_jdot_qdot(model(), data(), bias), DynamicsStatus::ok);
    ASSERT_EQ(forward_kinematics(model(), plus, integrated(model(), q, v, eps)), DynamicsStatus::ok);
    ASSERT_EQ(forward_kinematics(model(), minus, integrated(model(), q, v, -eps)), DynamicsStatus::ok);
    ASSERT_EQ(com_jacobian(model(), plus), DynamicsStatus::ok);
    ASSERT_EQ(com_jacobian(model(), minus), DynamicsStatus::ok);
    const Vector3 fd = (plus.com_jacobian() * v - minus.com_jacobian() * v) / (2 * eps);
    worst = std::max(worst, (fd - bias).cwiseAbs().maxCoeff() / std::max(1.0, fd.cwiseAbs().maxCoeff()));
  }
  std::cout << "CoM J̇q̇ vs finite differences: worst relative " << worst << "\n";
  EXPECT_LT(worst, 1e-7);
  Vector3 out;
  ASSERT_EQ(forward_kinematics(model(), data(), q), DynamicsStatus::ok);
  EXPECT_EQ(com_jdot_qdot(model(), data(), out), DynamicsStatus::no_velocity);
}

// g(q) = -m J_comᵀ gravity; CoM Jacobian vs differences; CoM velocity = J_com v.
TEST_P(DynamicsTest, GravityAndComJacobian) {
  Eigen::VectorXd q;
  Eigen::VectorXd v;
  const int nv = model().nv();
  Data plus(model());
  Data minus(model());
  const double eps = 1e-6;
  double worst_g = 0.0;
  double worst_j = 0.0;
  double worst_v = 0.0;
  for (int s = 0; s < 20; ++s) {
    random_state(model(), rng_, q, v);
    ASSERT_EQ(generalized_gravity(model(), data(), q), DynamicsStatus::ok);
    ASSERT_EQ(forward_kinematics(model(), data(), q, v), DynamicsStatus::ok);
    ASSERT_EQ(com_jacobian(model(), data()), DynamicsStatus::ok);
    const Eigen::VectorXd g_expected = -model().total_mass() * data().com_jacobian().transpose() * model().gravity();
    worst_g = std::max(worst_g, (data().generalized_gravity() - g_expected).cwiseAbs().maxCoeff() / g_expected.cwiseAbs().maxCoeff());
    worst_v = std::max(worst_v, (data().com_velocity() - data().com_jacobian() * v).cwiseAbs().maxCoeff());
    for (int k = 0; k < nv; ++k) {
      const Eigen::VectorXd e = Eigen::VectorXd::Unit(nv, k);
      ASSERT_EQ(forward_kinematics(model(), plus, integrated(model(), q, e, eps)), DynamicsStatus::ok);
      ASSERT_EQ(forward_kinematics(model(), minus, integrated(model(), q, e, -eps)), DynamicsStatus::ok);
      ASSERT_EQ(center_of_mass(model(), plus), DynamicsStatus::ok);
      ASSERT_EQ(center_of_mass(model(), minus), DynamicsStatus::ok);
      const Vector3 fd = (plus.com() - minus.com()) / (2 * eps);
      worst_j = std::max(worst_j, (fd - data().com_jacobian().col(k)).cwiseAbs().maxCoeff());
    }
  }
  std::cout << "g vs -m J_comᵀ g0: " << worst_g << "; J_com vs differences: " << worst_j << "; v_com vs J_com v: " << worst_v << "\n";
  EXPECT_LT(worst_g, 1e-12);
  EXPECT_LT(worst_j, 1e-8);
  EXPECT_LT(worst_v, 1e-12);
}

// Centroidal momentum: linear part m v_com; whole vector equals the base rows of M v (momentum
// about the base origin in base axes) moved to the CoM in world axes.
TEST_P(DynamicsTest, CentroidalMomentumMatchesMassMatrix) {
  Eigen::VectorXd q;
  Eigen::VectorXd v;
  double worst = 0.0;
  for (int s = 0; s < 20; ++s) {
    random_state(model(), rng_, q, v);
    ASSERT_EQ(compute_all_terms(model(), data(), q, v), DynamicsStatus::ok);
    const Vector6& hg = data().centroidal_momentum();
    const Vector3 l = model().total_mass() * data().com_velocity();
    worst = std::max(worst, (hg.head<3>() - l).cwiseAbs().maxCoeff());
    const Vector6 base_momentum = (data().mass_matrix() * v).head<6>();
    const Vector6 world = force_act(data().body_placement(0), base_momentum);
    Vector6 expected;
    expected.head<3>() = world.head<3>();
    expected.tail<3>() = world.tail<3>() - data().com().cross(world.head<3>());
    worst = std::max(worst, (hg - expected).cwiseAbs().maxCoeff());
  }
  std::cout << "centroidal momentum vs M v: worst " << worst << "\n";
  EXPECT_LT(worst, 1e-11);
}

// compute_all_terms gives the same numbers as the individual algorithms and leaves the
// velocity kinematics valid.
TEST_P(DynamicsTest, ComputeAllTermsEqualsIndividualAlgorithms) {
  Eigen::VectorXd q;
  Eigen::VectorXd v;
  random_state(model(), rng_, q, v);
  Data single(model());
  ASSERT_EQ(compute_all_terms(model(), data(), q, v), DynamicsStatus::ok);
  ASSERT_EQ(crba(model(), single, q), DynamicsStatus::ok);
  EXPECT_EQ(data().mass_matrix(), single.mass_matrix());
  ASSERT_EQ(nonlinear_effects(model(), single, q, v), DynamicsStatus::ok);
  EXPECT_EQ(data().nonlinear_effects(), single.nonlinear_effects());
  ASSERT_EQ(generalized_gravity(model(), single, q), DynamicsStatus::ok);
  EXPECT_EQ(data().generalized_gravity(), single.generalized_gravity());
  ASSERT_EQ(forward_kinematics(model(), single, q, v), DynamicsStatus::ok);
  ASSERT_EQ(com_jacobian(model(), single), DynamicsStatus::ok);
  EXPECT_EQ(data().com_jacobian(), single.com_jacobian());
  EXPECT_EQ(data().com_velocity(), single.com_velocity());
  ASSERT_TRUE(data().has_velocity());
  const int f = model().num_frames() - 1;
  Vector6 a;
  Vector6 b;
  ASSERT_EQ(frame_jdot_qdot(model(), data(), f, a), DynamicsStatus::ok);
  ASSERT_EQ(frame_jdot_qdot(model(), single, f, b), DynamicsStatus::ok);
  EXPECT_EQ(a, b);
  ASSERT_EQ(frame_velocity(model(), data(), f, ReferenceFrame::local, a), DynamicsStatus::ok);
  ASSERT_EQ(frame_velocity(model(), single, f, ReferenceFrame::local, b), DynamicsStatus::ok);
  EXPECT_EQ(a, b);
  // The dynamics algorithms invalidate velocity kinematics (placements may be for another q).
  ASSERT_EQ(crba(model(), single, q), DynamicsStatus::ok);
  EXPECT_FALSE(single.has_velocity());
}

// The dedicated gravity pass (subtree masses and CoMs, no RNEA) equals RNEA at v = a = 0, and the
// mass matrix in base coordinates equals the one assembled from RNEA columns (M e_k = τ(a = e_k) − g).
TEST_P(DynamicsTest, GravityPassAndMassMatrixEqualRneaColumns) {
  Eigen::VectorXd q;
  Eigen::VectorXd v;
  const int nv = model().nv();
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(nv);
  Data rnea_data(model());
  double worst_g = 0.0;
  double worst_m = 0.0;
  for (int s = 0; s < 20; ++s) {
    random_state(model(), rng_, q, v);
    ASSERT_EQ(generalized_gravity(model(), data(), q), DynamicsStatus::ok);
    ASSERT_EQ(rnea(model(), rnea_data, q, zero, zero), DynamicsStatus::ok);
    const Eigen::VectorXd g_rnea = rnea_data.tau();
    worst_g = std::max(worst_g, (data().generalized_gravity() - g_rnea).cwiseAbs().maxCoeff() / g_rnea.cwiseAbs().maxCoeff());
    ASSERT_EQ(crba(model(), data(), q), DynamicsStatus::ok);
    for (int k = 0; k < nv; ++k) {
      Eigen::VectorXd a = zero;
      a(k) = 1.0;
      ASSERT_EQ(rnea(model(), rnea_data, q, zero, a), DynamicsStatus::ok);
      const Eigen::VectorXd col = rnea_data.tau() - g_rnea;
      worst_m = std::max(worst_m, (data().mass_matrix().col(k) - col).cwiseAbs().maxCoeff() /
                                      data().mass_matrix().cwiseAbs().maxCoeff());
    }
  }
  std::cout << "gravity pass vs RNEA: worst relative " << worst_g << "; M vs RNEA columns " << worst_m << "\n";
  EXPECT_LT(worst_g, 1e-13);
  EXPECT_LT(worst_m, 1e-13);
}

TEST_P(DynamicsTest, IntegrateAndDifferenceAreInverse) {
  Eigen::VectorXd q;
  Eigen::VectorXd v;
  Eigen::VectorXd q1(model().nq());
  Eigen::VectorXd back(model().nv());
  for (int s = 0; s < 20; ++s) {
    random_state(model(), rng_, q, v);
    ASSERT_EQ(integrate(model(), q, v, 0.7, q1), DynamicsStatus::ok);
    EXPECT_NEAR(q1.segment<4>(3).norm(), 1.0, 1e-15);
    ASSERT_EQ(difference(model(), q, q1, back), DynamicsStatus::ok);
    EXPECT_LT((back - 0.7 * v).cwiseAbs().maxCoeff(), 1e-12);
    // Aliasing input and output.
    Eigen::VectorXd alias = q;
    ASSERT_EQ(integrate(model(), alias, v, 0.7, alias), DynamicsStatus::ok);
    EXPECT_LT((alias - q1).cwiseAbs().maxCoeff(), 1e-15);
  }
  // Constant base twist: a pure rotation about the base z axis at 1 rad/s for pi/2 s.
  Eigen::VectorXd q0 = model().neutral_configuration();
  Eigen::VectorXd w = Eigen::VectorXd::Zero(model().nv());
  w(5) = 1.0;
  w(0) = 1.0;  // and forward at 1 m/s in the (turning) base frame: a quarter circle of radius 1
  ASSERT_EQ(integrate(model(), q0, w, M_PI / 2, q1), DynamicsStatus::ok);
  EXPECT_LT((q1.head<3>() - Vector3(1.0, 1.0, 0.0)).norm(), 1e-12);
  EXPECT_LT((q1.segment<4>(3) - Eigen::Vector4d(0, 0, std::sin(M_PI / 4), std::cos(M_PI / 4))).norm(), 1e-12);
}

TEST_P(DynamicsTest, NonUnitQuaternionIsNormalised) {
  Eigen::VectorXd q;
  Eigen::VectorXd v;
  random_state(model(), rng_, q, v);
  Data scaled(model());
  Eigen::VectorXd q2 = q;
  q2.segment<4>(3) *= 3.0;
  ASSERT_EQ(compute_all_terms(model(), data(), q, v), DynamicsStatus::ok);
  ASSERT_EQ(compute_all_terms(model(), scaled, q2, v), DynamicsStatus::ok);
  EXPECT_LT((data().mass_matrix() - scaled.mass_matrix()).cwiseAbs().maxCoeff(), 1e-14);
  EXPECT_LT((data().nonlinear_effects() - scaled.nonlinear_effects()).cwiseAbs().maxCoeff(), 1e-12);
  q2.segment<4>(3).setZero();
  EXPECT_EQ(forward_kinematics(model(), scaled, q2), DynamicsStatus::invalid_quaternion);
  q2.segment<4>(3) << 0, 0, std::nan(""), 1;
  EXPECT_EQ(crba(model(), scaled, q2), DynamicsStatus::invalid_quaternion);
}

TEST_P(DynamicsTest, BadSizesAndIndicesReturnStatus) {
  const Eigen::VectorXd q = model().neutral_configuration();
  const Eigen::VectorXd v = Eigen::VectorXd::Zero(model().nv());
  const Eigen::VectorXd short_q = Eigen::VectorXd::Zero(model().nq() - 1);
  const Eigen::VectorXd short_v = Eigen::VectorXd::Zero(model().nv() - 1);
  EXPECT_EQ(forward_kinematics(model(), data(), short_q), DynamicsStatus::wrong_q_size);
  EXPECT_EQ(forward_kinematics(model(), data(), q, short_v), DynamicsStatus::wrong_v_size);
  EXPECT_EQ(rnea(model(), data(), q, v, short_v), DynamicsStatus::wrong_a_size);
  EXPECT_EQ(crba(model(), data(), short_q), DynamicsStatus::wrong_q_size);
  EXPECT_EQ(nonlinear_effects(model(), data(), q, short_v), DynamicsStatus::wrong_v_size);
  EXPECT_EQ(generalized_gravity(model(), data(), short_q), DynamicsStatus::wrong_q_size);
  Matrix6X j(6, model().nv());
  Matrix6X wrong(6, model().nv() + 1);
  ASSERT_EQ(forward_kinematics(model(), data(), q), DynamicsStatus::ok);
  EXPECT_EQ(frame_jacobian(model(), data(), model().num_frames(), ReferenceFrame::local, j), DynamicsStatus::invalid_frame);
  EXPECT_EQ(frame_jacobian(model(), data(), -1, ReferenceFrame::local, j), DynamicsStatus::invalid_frame);
  EXPECT_EQ(frame_jacobian(model(), data(), 0, ReferenceFrame::local, wrong), DynamicsStatus::wrong_output_size);
  Vector6 out;
  EXPECT_EQ(frame_jdot_qdot(model(), data(), 0, out), DynamicsStatus::no_velocity);
  EXPECT_EQ(frame_velocity(model(), data(), 0, ReferenceFrame::local, out), DynamicsStatus::no_velocity);
  EXPECT_EQ(centroidal_momentum(model(), data()), DynamicsStatus::no_velocity);
  Eigen::VectorXd q_out(model().nq() + 1);
  EXPECT_EQ(integrate(model(), q, v, 0.1, q_out), DynamicsStatus::wrong_output_size);
  EXPECT_STREQ(to_string(DynamicsStatus::invalid_quaternion), "invalid_quaternion");
  // Data of another model is refused.
  const Model other = Model::from_urdf_file(test::source_dir() / "tests" / "data" / "urdf" / "massless_intermediate.urdf");
  Data foreign(other);
  EXPECT_EQ(forward_kinematics(model(), foreign, q), DynamicsStatus::data_mismatch);
  EXPECT_EQ(crba(model(), foreign, q), DynamicsStatus::data_mismatch);
  EXPECT_EQ(frame_jacobian(model(), foreign, 0, ReferenceFrame::local, j), DynamicsStatus::data_mismatch);
  EXPECT_EQ(com_jacobian(model(), foreign), DynamicsStatus::data_mismatch);
  EXPECT_EQ(compute_all_terms(model(), foreign, q, v), DynamicsStatus::data_mismatch);
}

// Everything a control cycle computes for one state, inside an allocation counter.
TEST_P(DynamicsTest, ComputingEverythingAllocatesNothing) {
  Eigen::VectorXd q;
  Eigen::VectorXd v;
  random_state(model(), rng_, q, v);
  const Eigen::VectorXd a = Eigen::VectorXd::Constant(model().nv(), 0.3);
  Eigen::VectorXd q_next(model().nq());
  Eigen::VectorXd dq(model().nv());
  Matrix6X j(6, model().nv());
  Vector6 acc;
  Vector6 vel;
  const int frame = model().num_frames() - 1;
  bool all_ok = true;
  test::AllocationCounter counter;
  all_ok &= compute_all_terms(model(), data(), q, v) == DynamicsStatus::ok;
  all_ok &= forward_kinematics(model(), data(), q, v) == DynamicsStatus::ok;
  for (int f = 0; f < model().num_frames(); ++f) {
    all_ok &= frame_jacobian(model(), data(), f, ReferenceFrame::local_world_aligned, j) == DynamicsStatus::ok;
    all_ok &= frame_jacobian(model(), data(), f, ReferenceFrame::local, j) == DynamicsStatus::ok;
    all_ok &= frame_jdot_qdot(model(), data(), f, acc) == DynamicsStatus::ok;
    all_ok &= frame_velocity(model(), data(), f, ReferenceFrame::local, vel) == DynamicsStatus::ok;
  }
  all_ok &= center_of_mass(model(), data()) == DynamicsStatus::ok;
  Vector3 com_bias;
  all_ok &= com_jdot_qdot(model(), data(), com_bias) == DynamicsStatus::ok;
  all_ok &= com_jacobian(model(), data()) == DynamicsStatus::ok;
  all_ok &= centroidal_momentum(model(), data()) == DynamicsStatus::ok;
  all_ok &= crba(model(), data(), q) == DynamicsStatus::ok;
  all_ok &= rnea(model(), data(), q, v, a) == DynamicsStatus::ok;
  all_ok &= nonlinear_effects(model(), data(), q, v) == DynamicsStatus::ok;
  all_ok &= generalized_gravity(model(), data(), q) == DynamicsStatus::ok;
  all_ok &= integrate(model(), q, v, 0.001, q_next) == DynamicsStatus::ok;
  all_ok &= difference(model(), q, q_next, dq) == DynamicsStatus::ok;
  all_ok &= frame_jacobian(model(), data(), frame, ReferenceFrame::local, j) == DynamicsStatus::ok;
  EXPECT_EQ(counter.count(), 0U);
  EXPECT_TRUE(all_ok);
}

INSTANTIATE_TEST_SUITE_P(Robots, DynamicsTest, ::testing::Values("coman", "mixed_joints"));

}  // namespace
}  // namespace comand::control
