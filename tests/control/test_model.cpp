// control/model: URDF loading, joint order, merging of fixed joints, rejection of unsupported parts.

#include "control/dynamics.hpp"
#include "control/model.hpp"
#include "tests/support/paths.hpp"

#include <Eigen/Cholesky>
#include <gtest/gtest.h>

#include <cctype>
#include <cmath>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>

namespace comand::control {
namespace {

// Options with only the base link set (gravity and the rest at their defaults).
ModelOptions base_options(const std::string& base_link) {
  ModelOptions o;
  o.base_link = base_link;
  return o;
}

std::filesystem::path data_urdf(const std::string& name) { return test::source_dir() / "tests" / "data" / "urdf" / name; }
std::filesystem::path reference_urdf() { return test::reference_dir() / "coman" / "coman.urdf"; }
std::filesystem::path project_urdf() { return test::source_dir() / "config" / "robots" / "coman" / "coman.urdf"; }

std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Sum of every <mass value="..."/> in the file, read with a regex (independent of urdfdom).
double sum_of_masses(const std::string& text) {
  const std::regex mass(R"re(<mass\s+value\s*=\s*"([^"]*)")re");
  double total = 0.0;
  for (auto it = std::sregex_iterator(text.begin(), text.end(), mass); it != std::sregex_iterator(); ++it)
    total += std::stod((*it)[1].str());
  return total;
}

std::string load_error(const std::filesystem::path& p, const ModelOptions& options = {}) {
  try {
    (void)Model::from_urdf_file(p, options);
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

TEST(Model, ReferenceComanLoadsWithMeshesAbsent) {
  COMAND_REQUIRE_PATH(reference_urdf());
  const Model model = Model::from_urdf_file(reference_urdf());
  EXPECT_EQ(model.num_joints(), 29);
  EXPECT_EQ(model.nq(), 36);
  EXPECT_EQ(model.nv(), 35);
  EXPECT_EQ(model.num_bodies(), 30);
  EXPECT_EQ(model.root_link(), "base_link");
  EXPECT_NEAR(model.total_mass(), sum_of_masses(read_text(reference_urdf())), 1e-12);
  for (const char* frame : {"l_sole", "r_sole", "imu_link", "Waist", "LFoot", "RFoot", "gaze", "l_toe"})
    EXPECT_TRUE(model.find_frame(frame).has_value()) << frame;
  // Fixed children are merged: l_sole moves with LFoot's body, 9 cm below it.
  const FrameInfo& sole = model.frame(model.frame_id("l_sole"));
  const FrameInfo& foot = model.frame(model.frame_id("LFoot"));
  EXPECT_EQ(sole.body, foot.body);
  EXPECT_NEAR((sole.placement.translation - foot.placement.translation - Vector3(0, 0, -0.09)).norm(), 0.0, 1e-15);
  EXPECT_EQ(model.body_link(sole.body), "LFoot");
  // The head inertia of the public URDF is not physical: loaded as given, reported as a warning.
  bool warned = false;
  for (const std::string& w : model.warnings()) warned = warned || w.find("Xtion_body") != std::string::npos;
  EXPECT_TRUE(warned);
}

TEST(Model, ProjectComanLoads) {
  COMAND_REQUIRE_PATH(project_urdf());
  const Model model = Model::from_urdf_file(project_urdf(), base_options("Waist"));
  EXPECT_EQ(model.num_joints(), 23);
  EXPECT_EQ(model.body_link(0), "Waist");
  EXPECT_NEAR(model.total_mass(), sum_of_masses(read_text(project_urdf())), 1e-12);
}

TEST(Model, JointOrderIsDepthFirstWithSortedSiblings) {
  COMAND_REQUIRE_PATH(reference_urdf());
  const Model model = Model::from_urdf_file(reference_urdf());
  // Parents come before children; each subtree occupies a contiguous index range.
  for (int i = 1; i < model.num_bodies(); ++i) EXPECT_LT(model.parent(i), i);
  for (int i = 1; i < model.num_bodies(); ++i) {
    int last = i;
    for (int k = i + 1; k < model.num_bodies(); ++k) {
      int b = k;
      while (b > i) b = model.parent(b);
      if (b == i) {
        EXPECT_EQ(k, last + 1) << "subtree of " << model.joint(i - 1).name << " is not contiguous";
        last = k;
      }
    }
  }
  // Children of the pelvis in joint-name order: LHipSag < RHipSag < WaistLat.
  EXPECT_EQ(model.joint(0).name, "LHipSag");
  EXPECT_EQ(model.joint(6).name, "RHipSag");
  EXPECT_EQ(model.joint(12).name, "WaistLat");
  EXPECT_EQ(model.joint_id("LKneeSag"), 3);
  EXPECT_EQ(*model.find_joint("WaistYaw"), 14);
  EXPECT_FALSE(model.find_joint("nope").has_value());
  EXPECT_THROW((void)model.joint_id("nope"), std::out_of_range);
  EXPECT_THROW((void)model.frame_id("nope"), std::out_of_range);
}

TEST(Model, TiltedAxisIsNormalisedAndKept) {
  COMAND_REQUIRE_PATH(reference_urdf());
  const Model model = Model::from_urdf_file(reference_urdf());
  const int body = model.joint_id("WaistLat") + 1;
  const Vector6& s = model.subspace(body);
  EXPECT_NEAR(s.tail<3>().norm(), 1.0, 1e-15);
  EXPECT_NEAR(s(3), 0.93969262078 / std::hypot(0.93969262078, 0.34202014332), 1e-15);
  EXPECT_NEAR(s(5), 0.34202014332 / std::hypot(0.93969262078, 0.34202014332), 1e-15);
  EXPECT_TRUE(s.head<3>().isZero());
}

// Revolute joints about +x, +y or +z use closed-form rotations (Model::joint_kind); the same robot
// with every such axis negated goes through the general Rodrigues path. With those joint angles
// negated too, placements, M and g must agree (M and g with the signs of the flipped coordinates).
TEST(Model, CoordinateAxisJointsAgreeWithTheGeneralPath) {
  COMAND_REQUIRE_PATH(project_urdf());
  const std::string text = read_text(project_urdf());
  std::string flipped = text;
  for (const char* axis : {"1 0 0", "0 1 0", "0 0 1"}) {
    const std::string from = std::string("<axis xyz=\"") + axis + "\"";
    std::string to = std::string("<axis xyz=\"") + axis + "\"";
    to.replace(to.find('1'), 1, "-1");
    for (std::size_t at = flipped.find(from); at != std::string::npos; at = flipped.find(from, at + to.size()))
      flipped.replace(at, from.size(), to);
  }
  const Model fast = Model::from_urdf_string(text, "coman");
  const Model general = Model::from_urdf_string(flipped, "coman_flipped");
  ASSERT_EQ(fast.num_joints(), general.num_joints());
  Eigen::VectorXd sign = Eigen::VectorXd::Ones(fast.nv());
  int coordinate = 0;
  for (int b = 1; b < fast.num_bodies(); ++b) {
    const JointKind kind = fast.joint_kind(b);
    EXPECT_EQ(general.joint_kind(b), fast.is_prismatic(b) ? JointKind::prismatic : JointKind::revolute) << b;
    if (kind == JointKind::revolute_x || kind == JointKind::revolute_y || kind == JointKind::revolute_z) {
      EXPECT_EQ(fast.subspace(b).tail<3>(), Vector3::Unit(static_cast<int>(kind))) << b;
      sign(6 + b - 1) = -1.0;
      ++coordinate;
    }
    EXPECT_EQ(fast.tree_rotation_is_identity(b), fast.tree_placement(b).rotation == Matrix3::Identity()) << b;
  }
  EXPECT_EQ(coordinate, fast.num_joints() - 1);  // all but the tilted waist joint
  Data d_fast(fast);
  Data d_general(general);
  Eigen::VectorXd q = fast.neutral_configuration();
  for (int j = 0; j < fast.num_joints(); ++j) q(7 + j) = 0.3 * std::sin(1.7 * j + 0.4);
  q.segment<4>(3) = Eigen::Vector4d(0.1, -0.2, 0.3, 0.9).normalized();
  Eigen::VectorXd q_general = q;
  q_general.tail(fast.num_joints()).array() *= sign.tail(fast.num_joints()).array();
  ASSERT_EQ(forward_kinematics(fast, d_fast, q), DynamicsStatus::ok);
  ASSERT_EQ(forward_kinematics(general, d_general, q_general), DynamicsStatus::ok);
  for (int f = 0; f < fast.num_frames(); ++f) {
    EXPECT_LT((d_fast.frame_placement(f).rotation - d_general.frame_placement(f).rotation).cwiseAbs().maxCoeff(), 1e-14);
    EXPECT_LT((d_fast.frame_placement(f).translation - d_general.frame_placement(f).translation).cwiseAbs().maxCoeff(), 1e-14);
  }
  ASSERT_EQ(crba(fast, d_fast, q), DynamicsStatus::ok);
  ASSERT_EQ(crba(general, d_general, q_general), DynamicsStatus::ok);
  const Eigen::MatrixXd m_general = sign.asDiagonal() * d_general.mass_matrix() * sign.asDiagonal();
  EXPECT_LT((d_fast.mass_matrix() - m_general).cwiseAbs().maxCoeff(), 1e-13 * d_fast.mass_matrix().cwiseAbs().maxCoeff());
  ASSERT_EQ(generalized_gravity(fast, d_fast, q), DynamicsStatus::ok);
  ASSERT_EQ(generalized_gravity(general, d_general, q_general), DynamicsStatus::ok);
  const Eigen::VectorXd g_general = sign.asDiagonal() * d_general.generalized_gravity();
  EXPECT_LT((d_fast.generalized_gravity() - g_general).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(Model, MixedJointTypes) {
  const Model model = Model::from_urdf_file(data_urdf("mixed_joints.urdf"));
  ASSERT_EQ(model.num_joints(), 3);
  const JointInfo& spin = model.joint(model.joint_id("spin"));
  EXPECT_EQ(spin.type, JointType::continuous);
  EXPECT_TRUE(std::isinf(spin.lower) && spin.lower < 0);
  EXPECT_TRUE(std::isinf(spin.upper) && spin.upper > 0);
  const int slide = model.joint_id("slide");
  EXPECT_EQ(model.joint(slide).type, JointType::prismatic);
  EXPECT_TRUE(model.is_prismatic(slide + 1));
  EXPECT_NEAR(model.subspace(slide + 1).head<3>().norm(), 1.0, 1e-12);
  EXPECT_NEAR(model.total_mass(), 2.0 + 0.7 + 0.2 + 0.5 + 0.3, 1e-12);
  // arm1_plate (fixed) is merged into arm1's body, tip (massless) into slider's.
  EXPECT_EQ(model.frame(model.frame_id("arm1_plate")).body, model.joint_id("shoulder") + 1);
  EXPECT_NEAR(model.body_mass(model.joint_id("shoulder") + 1), 0.9, 1e-15);
  EXPECT_EQ(model.frame(model.frame_id("tip")).body, slide + 1);
  const Eigen::VectorXd q0 = model.neutral_configuration();
  EXPECT_EQ(q0.size(), model.nq());
  EXPECT_EQ(q0(6), 1.0);
  EXPECT_EQ(q0(7 + slide), 0.0);
}

TEST(Model, MergedInertiaMatchesUnmergedPhysics) {
  // arm1 + arm1_plate merged: the spatial inertia of the merged body equals the sum of both links'
  // spatial inertias expressed in arm1's frame.
  const Model model = Model::from_urdf_file(data_urdf("mixed_joints.urdf"));
  const int body = model.joint_id("shoulder") + 1;
  const Matrix6 arm1 = spatial_inertia(0.7, Vector3(0.1, 0, 0), Eigen::Vector3d(0.001, 0.004, 0.004).asDiagonal());
  Se3 plate_com;
  plate_com.rotation = Eigen::AngleAxisd(0.5, Vector3::UnitY()).toRotationMatrix() *
                       Eigen::AngleAxisd(0.3, Vector3::UnitX()).toRotationMatrix();
  plate_com.translation = Vector3(0.2, 0, 0) + Eigen::AngleAxisd(0.5, Vector3::UnitY()).toRotationMatrix() * Vector3(0, 0.02, 0);
  Matrix3 plate_inertia;
  plate_inertia << 0.0002, 0.00001, 0, 0.00001, 0.0003, 0, 0, 0, 0.0004;
  const Matrix6 plate = inertia_act(plate_com, spatial_inertia(0.2, Vector3::Zero(), plate_inertia));
  EXPECT_LT((model.inertia(body) - (arm1 + plate)).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(Model, BaseLinkRerootsTheFloatingBaseFrame) {
  COMAND_REQUIRE_PATH(reference_urdf());
  const Model root = Model::from_urdf_file(reference_urdf());
  const Model imu = Model::from_urdf_file(reference_urdf(), base_options("imu_link"));
  EXPECT_EQ(imu.body_link(0), "imu_link");
  EXPECT_NEAR(imu.total_mass(), root.total_mass(), 1e-12);
  // Same physical state: place the imu base where the imu_link frame of the root model is.
  Data d_root(root);
  Data d_imu(imu);
  Eigen::VectorXd q = root.neutral_configuration();
  q.tail(root.num_joints()).setConstant(0.2);
  ASSERT_EQ(forward_kinematics(root, d_root, q), DynamicsStatus::ok);
  const Se3& o_m_imu = d_root.frame_placement(root.frame_id("imu_link"));
  Eigen::VectorXd q_imu(q.size());
  q_imu << o_m_imu.translation, Eigen::Quaterniond(o_m_imu.rotation).coeffs(), q.tail(root.num_joints());
  ASSERT_EQ(forward_kinematics(imu, d_imu, q_imu), DynamicsStatus::ok);
  for (const char* frame : {"l_sole", "r_sole", "gaze", "base_link"}) {
    const Se3& a = d_root.frame_placement(root.frame_id(frame));
    const Se3& b = d_imu.frame_placement(imu.frame_id(frame));
    EXPECT_LT((a.translation - b.translation).norm(), 1e-12) << frame;
    EXPECT_LT((a.rotation - b.rotation).norm(), 1e-12) << frame;
  }
  // Joint-space block of M does not depend on the base frame choice.
  ASSERT_EQ(crba(root, d_root, q), DynamicsStatus::ok);
  ASSERT_EQ(crba(imu, d_imu, q_imu), DynamicsStatus::ok);
  const int n = root.num_joints();
  EXPECT_LT((d_root.mass_matrix().bottomRightCorner(n, n) - d_imu.mass_matrix().bottomRightCorner(n, n)).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(Model, BaseLinkBehindAMovableJointIsRejected) {
  COMAND_REQUIRE_PATH(reference_urdf());
  const std::string e = load_error(reference_urdf(), base_options("LFoot"));
  EXPECT_NE(e.find("LFoot"), std::string::npos) << e;
  EXPECT_NE(e.find("movable"), std::string::npos) << e;
  const std::string unknown = load_error(reference_urdf(), base_options("Pelvis"));
  EXPECT_NE(unknown.find("'Pelvis' is not a link"), std::string::npos) << unknown;
}

struct BadCase {
  const char* file;
  const char* expected;  // substring of the message
};

void PrintTo(const BadCase& c, std::ostream* os) { *os << c.file; }

std::string case_name(const ::testing::TestParamInfo<BadCase>& info) {
  std::string n = std::filesystem::path(info.param.file).stem().string();
  for (char& ch : n)
    if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
  return n;
}

class BadUrdf : public ::testing::TestWithParam<BadCase> {};

TEST_P(BadUrdf, IsRejectedWithAClearMessage) {
  const BadCase c = GetParam();
  const std::filesystem::path p = data_urdf(c.file);
  const std::string e = load_error(p);
  ASSERT_FALSE(e.empty()) << c.file << " loaded";
  EXPECT_NE(e.find(p.string()), std::string::npos) << e;  // names the file
  EXPECT_NE(e.find(c.expected), std::string::npos) << e;
}

INSTANTIATE_TEST_SUITE_P(
    Model, BadUrdf,
    ::testing::Values(BadCase{"two_roots.urdf", "root"}, BadCase{"floating_joint.urdf", "floating"},
                      BadCase{"planar_joint.urdf", "planar"}, BadCase{"massless_leaf.urdf", "zero mass and zero inertia"},
                      BadCase{"negative_mass.urdf", "mass"}, BadCase{"zero_axis.urdf", "axis"},
                      BadCase{"not_positive_inertia.urdf", "positive semi-definite"},
                      BadCase{"malformed.urdf", "not a valid URDF"}, BadCase{"does_not_exist.urdf", "cannot open"}),
    case_name);

TEST(Model, MasslessIntermediateLinkIsAccepted) {
  const Model model = Model::from_urdf_file(data_urdf("massless_intermediate.urdf"));
  EXPECT_EQ(model.num_joints(), 2);
  Data data(model);
  Eigen::VectorXd q = model.neutral_configuration();
  q(7) = 0.3;
  q(8) = -0.2;
  ASSERT_EQ(crba(model, data, q), DynamicsStatus::ok);
  const Eigen::LLT<Eigen::MatrixXd> llt(data.mass_matrix());
  EXPECT_EQ(llt.info(), Eigen::Success);
}

}  // namespace
}  // namespace comand::control
