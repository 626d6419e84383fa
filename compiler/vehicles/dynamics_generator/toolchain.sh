# Sourced by build.sh and build_tree.sh: where the wheels put the headers the generators
# compile against, and the compile command they share.
#
# Pinocchio and Boost come from `pin`'s cmeel prefix, CasADi and Eigen from the `casadi`
# wheel (no system Pinocchio, Boost or Eigen needed). PYTHON chooses the interpreter
# (default: the repository's .venv/bin/python, else python3); CXX the compiler (g++).
# Sets repo_root, generator_dir, PYTHON, CXX, casadi_dir and cmeel_prefix, or exits.

generator_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo_root="$(cd "${generator_dir}/../../.." && pwd)"
if [[ -z "${PYTHON:-}" ]]; then
  if [[ -x "${repo_root}/.venv/bin/python" ]]; then
    PYTHON="${repo_root}/.venv/bin/python"
  else
    PYTHON=python3
  fi
fi
CXX="${CXX:-g++}"

casadi_dir="$("${PYTHON}" -c 'import casadi, os; print(os.path.dirname(casadi.__file__))')"
cmeel_prefix="$("${PYTHON}" -c 'import sysconfig, os; print(os.path.join(sysconfig.get_paths()["purelib"], "cmeel.prefix"))')"

for required in \
  "${cmeel_prefix}/include/pinocchio/autodiff/casadi.hpp" \
  "${cmeel_prefix}/include/boost/version.hpp" \
  "${casadi_dir}/include/casadi/casadi.hpp" \
  "${casadi_dir}/include/eigen3/Eigen/Core" \
  "${casadi_dir}/libcasadi.so"; do
  if [[ ! -e "${required}" ]]; then
    echo "$(basename "$0"): missing ${required}; are the casadi and pin wheels installed for ${PYTHON}?" >&2
    exit 1
  fi
done

# compile_generator SOURCE OUTPUT [FLAG...]: a generator program linked to CasADi. The
# BOOST_MPL defines let Boost.MPL/Variant hold Pinocchio's joint collection (more than the
# preprocessed default of 20 types). -O1 keeps compile time and memory reasonable; the
# generator runs once, its speed does not matter.
compile_generator() {
  local source="$1" output="$2"
  shift 2
  "${CXX}" -std=c++17 -O1 \
    -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS \
    -DBOOST_MPL_LIMIT_LIST_SIZE=30 \
    -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 \
    "$@" \
    -isystem "${casadi_dir}/include" \
    -isystem "${casadi_dir}/include/eigen3" \
    -isystem "${cmeel_prefix}/include" \
    "${source}" \
    -o "${output}" \
    -L"${casadi_dir}" -lcasadi -Wl,-rpath,"${casadi_dir}"
}
