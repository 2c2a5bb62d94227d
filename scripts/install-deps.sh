#!/usr/bin/env bash
# Installs the Debian 12 packages sphnb needs to build, test and run its main
# job. Safe to run again; does nothing when everything is present.
# Usage: scripts/install-deps.sh        (as root, or with sudo available)
set -euo pipefail
packages=(
  build-essential cmake pkg-config
  libcmocka-dev
  libglew-dev libegl-dev libgles-dev libgl1-mesa-dri libegl-mesa0
  paraview paraview-dev python3-paraview
  # mpi-default-bin brings openmpi-bin: mpirun for the plugin_mpi_* tests
  mpi-default-dev mpi-default-bin libdouble-conversion-dev liblz4-dev libutfcpp-dev
  xvfb xauth
  python3-numpy python3-scipy python3-matplotlib python3-h5py python3-xlib
  time
  valgrind clang libclang-rt-14-dev
)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO=sudo
echo "install-deps: installing ${missing[*]}"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}" >/dev/null
