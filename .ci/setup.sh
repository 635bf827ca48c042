#!/usr/bin/env bash
# Sets up drakevs on a fresh Debian/Ubuntu machine: system packages, a virtual environment, the package.
# Usage: bash .ci/setup.sh [--with-browser]   (--with-browser adds headless Chromium for the replay-page test)
set -euo pipefail
cd "$(dirname "$0")/.."
apt_packages=()
command -v dot >/dev/null 2>&1 || apt_packages+=(graphviz)
# Xvfb: the virtual display of the gl render engine (RenderEngineGl, ~5x less CPU a rendered control period
# than RenderEngineVtk); without it, rendered vision falls back to vtk.
command -v Xvfb >/dev/null 2>&1 || apt_packages+=(xvfb)
if [[ "${1:-}" == "--with-browser" ]] && ! command -v chromium >/dev/null 2>&1; then apt_packages+=(chromium); fi
if (( ${#apt_packages[@]} )); then
  echo "installing Debian packages: ${apt_packages[*]}" >&2
  sudo_cmd=""; [[ $(id -u) -ne 0 ]] && sudo_cmd="sudo"
  $sudo_cmd apt-get update -qq >/dev/null
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq "${apt_packages[@]}" >/dev/null
fi
[[ -x .venv/bin/python ]] || python3 -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip >/dev/null
.venv/bin/python -m pip install -q -e '.[test,dask]'
