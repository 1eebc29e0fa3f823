#!/usr/bin/env bash
# Create (or update) the project-local environment .venv with pinned dependencies, the package
# itself (editable) and its interface package (auv_bangbang_interfaces, built with CMake and
# installed into .venv). Idempotent: a second run installs and builds nothing new.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PYTHON" -m venv .venv
fi
venv=$PWD/.venv
stamp=.venv/.requirements.sha
want=$(cat requirements.txt setup.py | sha256sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  .venv/bin/pip install --quiet --disable-pip-version-check -r requirements.txt
  .venv/bin/pip install --quiet --disable-pip-version-check --no-deps -e .
  echo "$want" > "$stamp"
fi
# the interfaces (the Surface action): the rosidl generators of the wheels, into the venv's
# prefix, where its Python and its library path find them (about 30 s on 2 cores)
interfaces=auv_bangbang_interfaces
stamp=.venv/.interfaces.sha
want=$(cat requirements.txt "$interfaces"/CMakeLists.txt "$interfaces"/package.xml \
  "$interfaces"/action/* | sha256sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  for tool in cmake c++; do
    command -v "$tool" > /dev/null || {
      echo "scripts/setup.sh: building $interfaces needs $tool (Debian/Ubuntu: apt install cmake g++)" >&2
      exit 1
    }
  done
  build=.venv/build/$interfaces
  rm -rf "$build" && mkdir -p "$build"
  (
    export VIRTUAL_ENV=$venv PATH=$venv/bin:$PATH AMENT_PREFIX_PATH=$venv
    cmake -S "$interfaces" -B "$build" -DCMAKE_INSTALL_PREFIX="$venv" -DBUILD_TESTING=OFF \
      -DPython3_EXECUTABLE="$venv/bin/python" > "$build.log" 2>&1 &&
      cmake --build "$build" -j "$(nproc)" >> "$build.log" 2>&1 &&
      cmake --install "$build" >> "$build.log" 2>&1
  ) || { tail -n 40 "$build.log" >&2; echo "building $interfaces failed (log: $build.log)" >&2; exit 1; }
  echo "$want" > "$stamp"
fi
