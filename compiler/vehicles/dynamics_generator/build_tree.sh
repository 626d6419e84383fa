#!/usr/bin/env bash
# Generates the CasADi dynamics of an articulated vehicle (generate_tree_dynamics.cpp: RNEA and
# the CRBA's root block) from the description compiler/vehicles/articulated.py writes.
#
# Usage (from anywhere):  bash compiler/vehicles/dynamics_generator/build_tree.sh DESCRIPTION OUTPUT.casadi
#
# The generator is compiled once (about 2 minutes on an idle machine: Pinocchio's templates on
# casadi::SX are heavy) into $STLMISSION_CACHE/tree_dynamics (default ~/.cache/stlmission/tree_dynamics)
# and reused for every vehicle. Headers as build.sh: Pinocchio and Boost from `pin`'s cmeel
# prefix, CasADi and Eigen from the `casadi` wheel. PYTHON and CXX as in build.sh.
set -euo pipefail

if [[ $# -ne 2 ]]; then
  echo "usage: $0 DESCRIPTION OUTPUT.casadi" >&2
  exit 2
fi
description="$1"
output="$2"

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../../.." && pwd)"
generator_dir="${repo_root}/compiler/vehicles/dynamics_generator"
if [[ -z "${PYTHON:-}" ]]; then
  if [[ -x "${repo_root}/.venv/bin/python" ]]; then
    PYTHON="${repo_root}/.venv/bin/python"
  else
    PYTHON=python3
  fi
fi
CXX="${CXX:-g++}"
cache="${STLMISSION_CACHE:-${HOME}/.cache/stlmission}/tree_dynamics"
source_hash="$(sha256sum "${generator_dir}/generate_tree_dynamics.cpp" | cut -c1-16)"
generator="${cache}/generate_tree_dynamics_${source_hash}"

casadi_dir="$("${PYTHON}" -c 'import casadi, os; print(os.path.dirname(casadi.__file__))')"
cmeel_prefix="$("${PYTHON}" -c 'import sysconfig, os; print(os.path.join(sysconfig.get_paths()["purelib"], "cmeel.prefix"))')"

if [[ ! -x "${generator}" ]]; then
  mkdir -p "${cache}"
  scratch="$(mktemp "${cache}/generate_tree_dynamics.XXXXXX")"
  echo "build_tree.sh: compiling generate_tree_dynamics.cpp (once, about 2 minutes)" >&2
  # defines and flags as build.sh (Boost.MPL must hold Pinocchio's joint collection); RNEA's
  # joint visitor passes more arguments than Boost.Fusion's default invoke arity (6)
  "${CXX}" -std=c++17 -O1 \
    -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS \
    -DBOOST_MPL_LIMIT_LIST_SIZE=30 \
    -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 \
    -DBOOST_FUSION_INVOKE_MAX_ARITY=12 \
    -DBOOST_FUSION_INVOKE_PROCEDURE_MAX_ARITY=12 \
    -DBOOST_FUSION_INVOKE_FUNCTION_OBJECT_MAX_ARITY=12 \
    -isystem "${casadi_dir}/include" \
    -isystem "${casadi_dir}/include/eigen3" \
    -isystem "${cmeel_prefix}/include" \
    "${generator_dir}/generate_tree_dynamics.cpp" \
    -o "${scratch}" \
    -L"${casadi_dir}" -lcasadi -Wl,-rpath,"${casadi_dir}"
  mv "${scratch}" "${generator}"  # atomic: a concurrent build never runs half a file
fi

# a failed run never leaves a truncated artifact
"${generator}" "${description}" "${output}.partial"
mv "${output}.partial" "${output}"
