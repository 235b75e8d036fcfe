#!/usr/bin/env bash
# Installs what splat needs on a fresh Debian machine with Rust. Idempotent:
# it only calls apt when a package is missing.
set -euo pipefail
packages=(libhdf5-dev pkg-config fonts-dejavu-core python3-venv)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}"
fi
echo "system packages ok: ${packages[*]}"
