#!/usr/bin/env bash
# Generates the CasADi dynamics of an articulated vehicle (generate_tree_dynamics.cpp: RNEA and
# the CRBA's root block) from the description compiler/vehicles/articulated.py writes.
#
# Usage (from anywhere):  bash compiler/vehicles/dynamics_generator/build_tree.sh DESCRIPTION OUTPUT.casadi
#
# The generator is compiled once (about 2 minutes on an idle machine: Pinocchio's templates on
# casadi::SX are heavy) into $STLMISSION_CACHE/tree_dynamics (default ~/.cache/stlmission/tree_dynamics)
# and reused for every vehicle. Headers, PYTHON and CXX as in toolchain.sh.
set -euo pipefail

if [[ $# -ne 2 ]]; then
  echo "usage: $0 DESCRIPTION OUTPUT.casadi" >&2
  exit 2
fi
description="$1"
output="$2"

source "$(dirname "${BASH_SOURCE[0]}")/toolchain.sh"
cache="${STLMISSION_CACHE:-${HOME}/.cache/stlmission}/tree_dynamics"
# the generator and the flags it is compiled with name the cached program
source_hash="$(cat "${generator_dir}/generate_tree_dynamics.cpp" "${generator_dir}/toolchain.sh" | sha256sum | cut -c1-16)"
generator="${cache}/generate_tree_dynamics_${source_hash}"

if [[ ! -x "${generator}" ]]; then
  mkdir -p "${cache}"
  scratch="$(mktemp "${cache}/generate_tree_dynamics.XXXXXX")"
  echo "build_tree.sh: compiling generate_tree_dynamics.cpp (once, about 2 minutes)" >&2
  # RNEA's joint visitor passes more arguments than Boost.Fusion's default invoke arity (6)
  compile_generator "${generator_dir}/generate_tree_dynamics.cpp" "${scratch}" \
    -DBOOST_FUSION_INVOKE_MAX_ARITY=12 \
    -DBOOST_FUSION_INVOKE_PROCEDURE_MAX_ARITY=12 \
    -DBOOST_FUSION_INVOKE_FUNCTION_OBJECT_MAX_ARITY=12
  mv "${scratch}" "${generator}"  # atomic: a concurrent build never runs half a file
fi

# a failed run never leaves a truncated artifact
"${generator}" "${description}" "${output}.partial"
mv "${output}.partial" "${output}"
