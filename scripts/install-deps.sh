#!/usr/bin/env bash
# Installs slugflow's build dependencies from Debian 12 packages, only if missing.
#   bash scripts/install-deps.sh          # the build, the tests, the benchmarks
#   bash scripts/install-deps.sh --fuzz   # also clang and its libFuzzer runtime (fuzz/, CI's fuzz step)
set -euo pipefail
pkgs=(build-essential cmake libeigen3-dev libxsimd-dev libtbb-dev libbenchmark-dev
      libgtest-dev libtomlplusplus-dev libcli11-dev libfmt-dev nlohmann-json3-dev)
for arg in "$@"; do
  case "$arg" in
    --fuzz) pkgs+=(clang libclang-rt-14-dev) ;;  # Debian 12: clang 14; the runtime is only "recommended"
    *) echo "install-deps.sh: unknown option '$arg' (allowed: --fuzz)" >&2; exit 1 ;;
  esac
done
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
