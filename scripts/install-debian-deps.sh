#!/usr/bin/env bash
# Installs the Debian 12 packages that silodem's build, tests and plots need, and nothing else.
# Does nothing (no apt-get at all) when every one of them is already installed.
# The one list of them is here; the README and .ci/run call this script.
set -euo pipefail

packages=(
  # build
  cmake ninja-build g++ patch
  # libraries
  libeigen3-dev libhdf5-dev libfmt-dev nlohmann-json3-dev libtomlplusplus-dev libcli11-dev
  # tests
  libgtest-dev libgmock-dev
  # sweeps over MPI ranks (the tests spread one over two)
  libopenmpi-dev openmpi-bin
  # plots and the tests' HDF5 reader (Debian's /usr/bin/python3)
  python3 python3-h5py python3-matplotlib python3-numpy
)

if [ "${1:-}" = "--list" ]; then
  printf '%s\n' "${packages[@]}"
  exit 0
fi

missing=()
for p in "${packages[@]}"; do
  status=$(dpkg-query -W -f='${db:Status-Status}' "$p" 2>/dev/null || true)
  [ "$status" = "installed" ] || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-debian-deps: all ${#packages[@]} packages are installed"
  exit 0
fi

echo "install-debian-deps: installing ${missing[*]}"
sudo=()
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "install-debian-deps: run as root or install sudo" >&2; exit 2; }
  sudo=(sudo)
fi
export DEBIAN_FRONTEND=noninteractive
"${sudo[@]}" apt-get update -q
"${sudo[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}"
