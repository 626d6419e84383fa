// Generates compiler/vehicles/artifacts/freeflyer_aba.casadi: Pinocchio's articulated-body algorithm
// (pinocchio::aba) for a single free-flying rigid body, evaluated on casadi::SX so that the
// result is a serialised casadi::Function that Python loads with casadi.Function.load.
//
// Why C++: the `pin` wheel on PyPI has no CasADi Python bindings, but it ships Pinocchio's
// headers (pinocchio/autodiff/casadi.hpp) and the `casadi` wheel ships libcasadi.so, its
// headers and Eigen. Compiling this file once and committing its output means users need no
// compiler. Regenerate with `bash compiler/vehicles/dynamics_generator/build.sh` from the repository root.
//
// Function "freeflyer_aba"(q, v, tau, inertial) -> (a):
//   q        (7)  free-flyer configuration: position [m] of the body origin in the world,
//                 then the unit quaternion (x, y, z, w) of the body-to-world rotation.
//   v        (6)  body twist in the LOCAL (body) frame: linear velocity of the body origin
//                 [m/s], then angular velocity [rad/s] (Pinocchio's free-flyer convention).
//   tau      (6)  applied body wrench in the LOCAL frame, about the body origin:
//                 force [N], then torque [N m].
//   inertial (10) mass [kg]; centre of mass (x, y, z) [m] in the body frame; rotational
//                 inertia about the centre of mass [kg m^2] in body axes, as the six unique
//                 entries in Pinocchio's Symmetric3 order (xx, xy, yy, xz, yz, zz).
//   a        (6)  time derivative of v (Pinocchio's ddq for the free-flyer): body-frame
//                 spatial acceleration, linear [m/s^2] then angular [rad/s^2].
//
// Gravity: the model's gravity is ZERO. For a single rigid body a uniform gravity field adds
// exactly R^T g to the linear part of `a` and nothing to the angular part, so the caller
// (compiler/vehicles/dynamics.py) adds the vehicle file's gravity in the world frame. This keeps the
// value of g in the vehicle file rather than baked into the artifact.

#include <pinocchio/autodiff/casadi.hpp>

// Pinocchio 4 headers: multibody.hpp brings ModelTpl and DataTpl, aba.hpp the algorithm.
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>

#include <casadi/casadi.hpp>

#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

namespace
{
  using ADScalar = casadi::SX;
  using ADModel = pinocchio::ModelTpl<ADScalar>;
  using ADData = ADModel::Data;
  using ADVector = Eigen::Matrix<ADScalar, Eigen::Dynamic, 1>;

  // Copies the entries of a casadi column symbol into an Eigen vector of SX scalars.
  ADVector to_eigen(const casadi::SX & symbol)
  {
    ADVector out(symbol.size1());
    for (casadi_int k = 0; k < symbol.size1(); ++k)
      out[k] = symbol(k);
    return out;
  }
} // namespace

int main(int argc, char ** argv)
{
  if (argc != 2)
  {
    std::cerr << "usage: " << argv[0] << " OUTPUT.casadi\n";
    return EXIT_FAILURE;
  }
  const std::string output_path = argv[1];

  const casadi::SX q = casadi::SX::sym("q", 7);
  const casadi::SX v = casadi::SX::sym("v", 6);
  const casadi::SX tau = casadi::SX::sym("tau", 6);
  const casadi::SX inertial = casadi::SX::sym("inertial", 10);

  // The inertia of the body, built from the symbolic inputs.
  const ADScalar mass = inertial(0);
  ADModel::Vector3 com;
  com << inertial(1), inertial(2), inertial(3);
  const pinocchio::Symmetric3Tpl<ADScalar> rotational_inertia(
    inertial(4), inertial(5), inertial(6), inertial(7), inertial(8), inertial(9));
  const pinocchio::InertiaTpl<ADScalar> body_inertia(mass, com, rotational_inertia);

  // One free-flyer joint carrying one body whose frame coincides with the joint frame.
  // Built directly with SX scalars so no double-precision model needs instantiating.
  ADModel model;
  const pinocchio::JointIndex base = model.addJoint(
    0, pinocchio::JointModelFreeFlyerTpl<ADScalar>(), pinocchio::SE3Tpl<ADScalar>::Identity(),
    "base");
  model.appendBodyToJoint(base, body_inertia, pinocchio::SE3Tpl<ADScalar>::Identity());
  model.gravity.setZero(); // see the header comment: the caller adds gravity.

  ADData data(model);
  pinocchio::aba(model, data, to_eigen(q), to_eigen(v), to_eigen(tau));

  casadi::SX a(model.nv, 1);
  for (Eigen::DenseIndex k = 0; k < model.nv; ++k)
    a(k) = data.ddq[k];

  const casadi::Function aba_function(
    "freeflyer_aba", casadi::SXVector{q, v, tau, inertial}, casadi::SXVector{a},
    std::vector<std::string>{"q", "v", "tau", "inertial"}, std::vector<std::string>{"a"});
  aba_function.save(output_path);
  std::cout << "wrote " << output_path << " (" << aba_function.n_nodes() << " SX nodes)\n";
  return EXIT_SUCCESS;
}
