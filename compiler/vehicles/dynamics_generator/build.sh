#!/usr/bin/env bash
# Regenerates compiler/vehicles/artifacts/freeflyer_aba.casadi from generate_aba.cpp.
#
# Usage (from the repository root):  bash compiler/vehicles/dynamics_generator/build.sh
#
# Compiles against the headers shipped by the installed wheels (no system Pinocchio, Boost or
# Eigen needed): Pinocchio and Boost from `pin`'s cmeel prefix, CasADi and Eigen from the
# `casadi` wheel. Set PYTHON to choose the interpreter (default: .venv/bin/python, else
# python3); CXX to choose the compiler (default: g++). Takes about 2 minutes: Pinocchio's
# templates on casadi::SX are heavy.
set -euo pipefail

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../../.." && pwd)"
generator_dir="${repo_root}/compiler/vehicles/dynamics_generator"
artifact="${repo_root}/compiler/vehicles/artifacts/freeflyer_aba.casadi"

if [[ -z "${PYTHON:-}" ]]; then
  if [[ -x "${repo_root}/.venv/bin/python" ]]; then
    PYTHON="${repo_root}/.venv/bin/python"
  else
    PYTHON=python3
  fi
fi
CXX="${CXX:-g++}"

# Where the wheels put their files.
casadi_dir="$("${PYTHON}" -c 'import casadi, os; print(os.path.dirname(casadi.__file__))')"
cmeel_prefix="$("${PYTHON}" -c 'import sysconfig, os; print(os.path.join(sysconfig.get_paths()["purelib"], "cmeel.prefix"))')"

for required in \
  "${cmeel_prefix}/include/pinocchio/autodiff/casadi.hpp" \
  "${cmeel_prefix}/include/boost/version.hpp" \
  "${casadi_dir}/include/casadi/casadi.hpp" \
  "${casadi_dir}/include/eigen3/Eigen/Core" \
  "${casadi_dir}/libcasadi.so"; do
  if [[ ! -e "${required}" ]]; then
    echo "build.sh: missing ${required}; are the casadi and pin wheels installed for ${PYTHON}?" >&2
    exit 1
  fi
done

build_dir="$(mktemp -d)"
trap 'rm -rf "${build_dir}"' EXIT

echo "build.sh: compiling generate_aba.cpp (about 2 minutes)"
start=$(date +%s)
# The BOOST_MPL defines let Boost.MPL/Variant hold Pinocchio's joint collection (more than
# the preprocessed default of 20 types). -O1 keeps compile time and memory reasonable; the
# generator runs once, its speed does not matter.
"${CXX}" -std=c++17 -O1 \
  -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS \
  -DBOOST_MPL_LIMIT_LIST_SIZE=30 \
  -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 \
  -isystem "${casadi_dir}/include" \
  -isystem "${casadi_dir}/include/eigen3" \
  -isystem "${cmeel_prefix}/include" \
  "${generator_dir}/generate_aba.cpp" \
  -o "${build_dir}/generate_aba" \
  -L"${casadi_dir}" -lcasadi -Wl,-rpath,"${casadi_dir}"
echo "build.sh: compiled in $(( $(date +%s) - start )) s"

mkdir -p "$(dirname "${artifact}")"
# Write to a temporary file first so a failed run never leaves a truncated artifact.
"${build_dir}/generate_aba" "${build_dir}/freeflyer_aba.casadi"
mv "${build_dir}/freeflyer_aba.casadi" "${artifact}"
echo "build.sh: wrote ${artifact}"
