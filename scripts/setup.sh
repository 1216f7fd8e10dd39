#!/usr/bin/env bash
# Fresh-machine set-up: Debian packages for offscreen rendering (EGL on Mesa) and ffmpeg (which
# mediapy.read_video / show_video call for the MP4s), a virtual environment in .venv, and the
# project with its test extra. Safe to run again. `--cuda` (a machine with an NVIDIA GPU): then JAX's
# CUDA wheels into the same .venv, so that jax.devices() lists the card.
set -euo pipefail
cuda=false
for a in "$@"; do
  case $a in
    --cuda) cuda=true ;;
    *) echo "setup: unknown option $a (options: --cuda)" >&2; exit 2 ;;
  esac
done
cd "$(dirname "$0")/.."
pkgs="libegl1 libegl-mesa0 libgl1-mesa-dri ffmpeg"
if command -v apt-get >/dev/null 2>&1 && ! dpkg -s $pkgs >/dev/null 2>&1; then
  sudo=""; [ "$(id -u)" = 0 ] || sudo="sudo"
  $sudo apt-get update -qq && DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq $pkgs >/dev/null \
    || echo "setup: could not install $pkgs; videos need them (everything else works)" >&2
fi
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e '.[test]'
if $cuda; then
  .venv/bin/python -m pip install -q -U "jax[cuda12]"
  .venv/bin/python -c "import jax; print(jax.devices())"
fi
