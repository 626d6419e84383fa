#!/usr/bin/env bash
# Regenerates compiler/vehicles/artifacts/freeflyer_aba.casadi from generate_aba.cpp.
#
# Usage (from the repository root):  bash compiler/vehicles/dynamics_generator/build.sh
#
# Compiles against the headers shipped by the installed wheels (toolchain.sh; PYTHON and CXX
# as there). Takes about 2 minutes: Pinocchio's templates on casadi::SX are heavy.
set -euo pipefail

source "$(dirname "${BASH_SOURCE[0]}")/toolchain.sh"
artifact="${repo_root}/compiler/vehicles/artifacts/freeflyer_aba.casadi"

build_dir="$(mktemp -d)"
trap 'rm -rf "${build_dir}"' EXIT

echo "build.sh: compiling generate_aba.cpp (about 2 minutes)"
start=$(date +%s)
compile_generator "${generator_dir}/generate_aba.cpp" "${build_dir}/generate_aba"
echo "build.sh: compiled in $(( $(date +%s) - start )) s"

mkdir -p "$(dirname "${artifact}")"
# Write to a temporary file first so a failed run never leaves a truncated artifact.
"${build_dir}/generate_aba" "${build_dir}/freeflyer_aba.casadi"
mv "${build_dir}/freeflyer_aba.casadi" "${artifact}"
echo "build.sh: wrote ${artifact}"
