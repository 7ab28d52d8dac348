# Sourced by every command in scripts/: the environment the project's Python processes run in.
# (Processes the launcher starts inherit it.)
# shellcheck shell=bash
export NUMBA_CACHE_DIR="${NUMBA_CACHE_DIR:-$root/.cache/numba}"   # compiled kernels, reused across runs
export MPLBACKEND="${MPLBACKEND:-Agg}"                             # plots without a display
# Same numbers on every x86-64 machine: numpy's AVX-512 variants of its math functions (sin, cos,
# exp, ...) round differently from the AVX2 ones, so a recorded run would depend on the CPU. Pin the
# AVX2 code paths (docs/architecture.md, "Determinism"). Set NPY_DISABLE_CPU_FEATURES= to override.
if [[ "$(uname -m)" == "x86_64" ]]; then
  export NPY_DISABLE_CPU_FEATURES="${NPY_DISABLE_CPU_FEATURES-X86_V4 AVX512_ICL AVX512_SPR}"
fi
