#!/usr/bin/env bash
# The published EKS package (ensemble-kalman-smoother 4.6.2) in its own venv, never a dependency of
# this project, and its multi-view smoother run on a folder of prediction CSVs (issue 15).
#
#   scripts/peer-eks.sh setup                      build the venv (once; prints its python)
#   scripts/peer-eks.sh python                     print the venv's python (building it if needed)
#   scripts/peer-eks.sh run IN_DIR OUT_DIR [CALIBRATION.toml] [--linear|--nonlinear]
#                                                  smooth IN_DIR's <view>.csv files with the package
#
# The venv lives under ${XDG_CACHE_HOME:-~/.cache}/mvpose-bench/peer-eks (PEER_EKS_VENV overrides);
# the package pulls its own jax. `bench compare-eks` calls `run` through this script.
set -euo pipefail
VERSION=4.6.2
VENV="${PEER_EKS_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/mvpose-bench/peer-eks}"
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"

setup() {
  if [ -x "$VENV/bin/python" ] && "$VENV/bin/python" -c "import eks" 2>/dev/null; then return; fi
  mkdir -p "$(dirname "$VENV")"
  python3 -m venv "$VENV"
  "$VENV/bin/python" -m pip install --quiet --upgrade pip
  "$VENV/bin/python" -m pip install --quiet "ensemble-kalman-smoother==$VERSION"
  "$VENV/bin/python" -c "import eks" >/dev/null
}

case "${1:-}" in
  setup) setup; echo "$VENV/bin/python" ;;
  python) setup; echo "$VENV/bin/python" ;;
  run) shift; setup; exec "$VENV/bin/python" "$HERE/peer_eks_driver.py" "$@" ;;
  *) sed -n '2,12p' "$0" >&2; exit 2 ;;
esac
