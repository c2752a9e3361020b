#!/usr/bin/env bash
# Create .venv with Python 3.11 and install the project, installing system packages first where missing.
# Idempotent: `make setup` runs it whenever pyproject.toml is newer than the install stamp.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_UPDATED=0
apt_install() {
  if ! command -v apt-get >/dev/null 2>&1; then
    echo "bootstrap: need these system packages but apt-get is missing: $*" >&2
    exit 1
  fi
  if [ "$APT_UPDATED" = 0 ]; then
    apt-get update -qq
    APT_UPDATED=1
  fi
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@"
}

PY="${PYTHON:-}"
if [ -z "$PY" ]; then
  for cand in python3.11 python3; do
    if command -v "$cand" >/dev/null 2>&1 && "$cand" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
      PY="$cand"
      break
    fi
  done
fi
if [ -z "$PY" ]; then
  apt_install python3.11 python3.11-venv
  PY=python3.11
fi
if ! "$PY" -c 'import venv, ensurepip' >/dev/null 2>&1; then
  apt_install python3.11-venv
fi

# open3d (a dependency) loads libusb-1.0 at import
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  apt_install libusb-1.0-0
fi

if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip 'setuptools>=77' wheel
.venv/bin/python -m pip install -q -e '.[dev,ml,ray]'
touch .venv/.installed
echo "bootstrap: environment ready in .venv"
