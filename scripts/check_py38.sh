#!/usr/bin/env bash
# The ROS-free unit tests on Python 3.8 (ROS Noetic's Python), in .venv38 with requirements-noetic.txt.
# The interpreter: $LF_PYTHON38, else python3.8 on PATH, else the newest ~/.pyenv/versions/3.8.*/bin/python.
# Without one it prints why and exits 0 (the check is skipped, not failed). Extra arguments go to pytest.
set -uo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"
PY38="${LF_PYTHON38:-}"
if [ -z "$PY38" ] && command -v python3.8 >/dev/null 2>&1 && python3.8 -c 'import sys' >/dev/null 2>&1; then
  PY38="$(command -v python3.8)"
fi
if [ -z "$PY38" ]; then
  PY38="$(ls -d "$HOME"/.pyenv/versions/3.8.*/bin/python 2>/dev/null | sort -V | tail -1)"
fi
if [ -z "$PY38" ] || ! "$PY38" -c 'import sys; assert sys.version_info[:2] == (3, 8)' >/dev/null 2>&1; then
  echo "[py38] skipped: no Python 3.8 interpreter (set LF_PYTHON38, or install one, e.g. pyenv install 3.8)"
  exit 0
fi
VENV="$REPO/.venv38"
STAMP="$VENV/.requirements.sha256"
WANT="$(sha256sum requirements-noetic.txt | cut -d' ' -f1)"
if [ ! -x "$VENV/bin/python" ] || [ "$(cat "$STAMP" 2>/dev/null)" != "$WANT" ]; then
  echo "[py38] creating $VENV with $PY38 ($("$PY38" --version 2>&1))"
  "$PY38" -m venv "$VENV" && "$VENV/bin/pip" install -q -r requirements-noetic.txt || {
    echo "[py38] FAILED: pip install -r requirements-noetic.txt" >&2; exit 1; }
  # The CPU torch wheel for 3.8 lives on PyTorch's own index, which the test machines cannot reach: only with
  # LF_PY38_TORCH_INDEX set (e.g. https://download.pytorch.org/whl/cpu) is it tried; without it DeepLSD's tests skip.
  if [ -n "${LF_PY38_TORCH_INDEX:-}" ]; then
    "$VENV/bin/pip" install -q 'torch==2.4.1' --index-url "$LF_PY38_TORCH_INDEX" >/dev/null 2>&1 \
      || echo "[py38] note: torch 2.4.1 not installable from $LF_PY38_TORCH_INDEX"
  else
    echo "[py38] no torch (set LF_PY38_TORCH_INDEX to a CPU index to install it): the DeepLSD tests skip"
  fi
  echo "$WANT" > "$STAMP"
fi
echo "[py38] $("$VENV/bin/python" --version 2>&1): ROS-free unit tests"
PYTHONPATH="$REPO/src" "$VENV/bin/python" -m pytest -q -p no:cacheprovider test/unit "$@"
