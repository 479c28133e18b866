#!/usr/bin/env bash
# aniposelib (Anipose's library) in its own venv, never a dependency of this project: it pulls
# opencv-contrib-python, which cannot share an environment with opencv-python-headless (issue 35).
#
#   scripts/peer-anipose.sh setup                   build the venv (once; prints its python)
#   scripts/peer-anipose.sh python                  print the venv's python (building it if needed)
#   scripts/peer-anipose.sh run IN.npz OUT.npz      aniposelib's triangulate_optim on IN.npz's points
#
# The venv lives under ${XDG_CACHE_HOME:-~/.cache}/mvpose-bench/peer-anipose (PEER_ANIPOSE_VENV overrides).
# IN.npz and OUT.npz: scripts/peer_anipose_driver.py.
set -euo pipefail
VERSION=0.8.0
VENV="${PEER_ANIPOSE_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/mvpose-bench/peer-anipose}"
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"

setup() {
  if [ -x "$VENV/bin/python" ] && "$VENV/bin/python" -c "import aniposelib" 2>/dev/null; then return; fi
  mkdir -p "$(dirname "$VENV")"
  python3 -m venv "$VENV"
  "$VENV/bin/python" -m pip install --quiet --upgrade pip
  "$VENV/bin/python" -m pip install --quiet "aniposelib==$VERSION"
  "$VENV/bin/python" -c "import aniposelib" >/dev/null
}

case "${1:-}" in
  setup) setup; echo "$VENV/bin/python" ;;
  python) setup; echo "$VENV/bin/python" ;;
  run) shift; setup; exec "$VENV/bin/python" "$HERE/peer_anipose_driver.py" "$@" ;;
  *) sed -n '2,10p' "$0" >&2; exit 2 ;;
esac
