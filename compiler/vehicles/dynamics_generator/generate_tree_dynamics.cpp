// Generates the CasADi dynamics of an articulated vehicle: a free-flying root body carrying a
// tree of revolute joints (an arm), with every inertia a constant read from a description
// file that compiler/vehicles/articulated.py writes from the URDF's Pinocchio model. The
// output is a serialised casadi::Function that Python loads with casadi.Function.load.
//
// Why C++: as generate_aba.cpp, Pinocchio's own algorithms on casadi::SX (the `pin` wheel has
// no CasADi bindings). The program is generic: it is compiled once and run per vehicle.
// Build and run: bash compiler/vehicles/dynamics_generator/build_tree.sh DESCRIPTION OUTPUT.casadi
//
// Description (whitespace-separated numbers, SI units):
//   n                                   number of revolute joints after the free flyer
//   m cx cy cz Ixx Ixy Iyy Ixz Iyz Izz  the root body: mass, CoM in the root frame, inertia
//                                       about the CoM (Pinocchio's Symmetric3 order)
//   then per joint, in Pinocchio's joint order (a parent precedes its children):
//   parent ax ay az R00 R01 R02 R10 R11 R12 R20 R21 R22 tx ty tz m cx cy cz Ixx Ixy Iyy Ixz Iyz Izz
//     parent: the parent joint's index (1 = the free flyer); (ax, ay, az): the unit axis in
//     the joint frame; R, t: the joint's placement in the parent joint's frame; then the
//     inertia of the links it carries, in the joint frame.
//
// Function "tree_dynamics"(q[7 + n], v[6 + n], wrench[6], qdd[n]) -> (a_base[6], tau[n]):
// the root's acceleration and the joint torques when the rotors' wrench acts on the root and
// the joints move at the accelerations qdd, with the free flyer's conventions
// (generate_aba.cpp): q = root position, quaternion (x, y, z, w), joint angles [rad];
// v = root body twist (LOCAL), joint rates [rad/s]; wrench about the root origin in root
// axes [N, N m]; a_base = the root's spatial acceleration (LOCAL) [m/s^2, rad/s^2].
//
// With the joints' accelerations given, the equations of motion M a + b = (wrench, tau) are
// solved by Pinocchio's RNEA at a_base = 0 (which gives b + M[:, joints] qdd) and the root's
// 6 x 6 block of the CRBA's mass matrix: a_base = M_bb^-1 (wrench - RNEA_b), tau = RNEA_j +
// M_jb a_base. That is one RNEA and one CRBA where the ABA would need 1 + n calls (the joint
// torques are unknown); its derivatives are about half the cost. Gravity is ZERO: for a
// free-floating tree a uniform field accelerates every body alike and adds exactly R^T g to
// the root's linear acceleration (the caller adds it), so g stays in the vehicle file.

#include <pinocchio/autodiff/casadi.hpp>

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <casadi/casadi.hpp>

#include <cstdlib>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

namespace
{
  using ADScalar = casadi::SX;
  using ADModel = pinocchio::ModelTpl<ADScalar>;
  using ADData = ADModel::Data;
  using ADVector = Eigen::Matrix<ADScalar, Eigen::Dynamic, 1>;

  ADVector to_eigen(const casadi::SX & symbol)
  {
    ADVector out(symbol.size1());
    for (casadi_int k = 0; k < symbol.size1(); ++k)
      out[k] = symbol(k);
    return out;
  }

  pinocchio::InertiaTpl<ADScalar> read_inertia(std::istream & in)
  {
    double m, cx, cy, cz, xx, xy, yy, xz, yz, zz;
    in >> m >> cx >> cy >> cz >> xx >> xy >> yy >> xz >> yz >> zz;
    ADModel::Vector3 com;
    com << cx, cy, cz;
    return pinocchio::InertiaTpl<ADScalar>(
      m, com, pinocchio::Symmetric3Tpl<ADScalar>(xx, xy, yy, xz, yz, zz));
  }
} // namespace

int main(int argc, char ** argv)
{
  if (argc != 3)
  {
    std::cerr << "usage: " << argv[0] << " DESCRIPTION OUTPUT.casadi\n";
    return EXIT_FAILURE;
  }
  std::ifstream in(argv[1]);
  int n = -1;
  in >> n;
  if (!in || n < 0)
  {
    std::cerr << argv[0] << ": " << argv[1] << ": expected the number of joints first\n";
    return EXIT_FAILURE;
  }

  ADModel model;
  const pinocchio::JointIndex base = model.addJoint(
    0, pinocchio::JointModelFreeFlyerTpl<ADScalar>(), pinocchio::SE3Tpl<ADScalar>::Identity(),
    "base");
  model.appendBodyToJoint(base, read_inertia(in), pinocchio::SE3Tpl<ADScalar>::Identity());
  for (int j = 0; j < n; ++j)
  {
    int parent;
    double axis[3], rotation[9], translation[3];
    in >> parent >> axis[0] >> axis[1] >> axis[2];
    for (double & r : rotation)
      in >> r;
    in >> translation[0] >> translation[1] >> translation[2];
    ADModel::Vector3 joint_axis;
    joint_axis << axis[0], axis[1], axis[2];
    pinocchio::SE3Tpl<ADScalar>::Matrix3 R;
    R << rotation[0], rotation[1], rotation[2], rotation[3], rotation[4], rotation[5],
      rotation[6], rotation[7], rotation[8];
    ADModel::Vector3 t;
    t << translation[0], translation[1], translation[2];
    const pinocchio::JointIndex joint = model.addJoint(
      static_cast<pinocchio::JointIndex>(parent),
      pinocchio::JointModelRevoluteUnalignedTpl<ADScalar>(joint_axis),
      pinocchio::SE3Tpl<ADScalar>(R, t), "joint_" + std::to_string(j));
    model.appendBodyToJoint(joint, read_inertia(in), pinocchio::SE3Tpl<ADScalar>::Identity());
  }
  if (!in)
  {
    std::cerr << argv[0] << ": " << argv[1] << ": the description ended early\n";
    return EXIT_FAILURE;
  }
  model.gravity.setZero(); // see the header comment: the caller adds gravity

  const casadi::SX q = casadi::SX::sym("q", model.nq);
  const casadi::SX v = casadi::SX::sym("v", model.nv);
  const casadi::SX wrench = casadi::SX::sym("wrench", 6);
  const casadi::SX qdd = casadi::SX::sym("qdd", n);
  ADData data(model);
  ADVector a = ADVector::Zero(model.nv);
  for (int k = 0; k < n; ++k)
    a[6 + k] = qdd(k);
  pinocchio::rnea(model, data, to_eigen(q), to_eigen(v), a);
  casadi::SX bias(model.nv, 1);
  for (Eigen::DenseIndex k = 0; k < model.nv; ++k)
    bias(k) = data.tau[k];
  pinocchio::crba(model, data, to_eigen(q)); // the upper triangle of data.M
  casadi::SX root_block(6, 6);
  casadi::SX coupling(n, 6); // M_jb
  for (Eigen::DenseIndex i = 0; i < 6; ++i)
  {
    for (Eigen::DenseIndex j = i; j < 6; ++j)
    {
      root_block(i, j) = data.M(i, j);
      root_block(j, i) = data.M(i, j);
    }
    for (int k = 0; k < n; ++k)
      coupling(k, i) = data.M(i, 6 + k);
  }
  const casadi::SX a_base = casadi::SX::solve(root_block, wrench - bias(casadi::Slice(0, 6)));
  const casadi::SX tau = bias(casadi::Slice(6, model.nv)) + casadi::SX::mtimes(coupling, a_base);
  const casadi::Function dynamics(
    "tree_dynamics", casadi::SXVector{q, v, wrench, qdd}, casadi::SXVector{a_base, tau},
    std::vector<std::string>{"q", "v", "wrench", "qdd"},
    std::vector<std::string>{"a_base", "tau"});
  dynamics.save(argv[2]);
  std::cout << "wrote " << argv[2] << " (" << dynamics.n_nodes() << " SX nodes)\n";
  return EXIT_SUCCESS;
}
