#!/usr/bin/env bash
# Installs slugflow's build dependencies from Debian 12 packages, only if missing.
set -euo pipefail
pkgs=(build-essential cmake libeigen3-dev libxsimd-dev libtbb-dev libbenchmark-dev
      libgtest-dev libtomlplusplus-dev libcli11-dev libfmt-dev nlohmann-json3-dev)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "installing: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"
fi
