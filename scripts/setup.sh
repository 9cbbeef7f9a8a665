#!/usr/bin/env bash
# Idempotent set-up: system renderer (Mesa lavapipe Vulkan) + .venv with the Python dependencies.
# Both README commands call this first; a second run only checks and returns.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

log() { printf '[setup] %s\n' "$*" >&2; }
as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }

# --- 1. Vulkan renderer ---------------------------------------------------------------------
# SAPIEN 3 needs a Vulkan device: an NVIDIA driver, or Mesa's lavapipe (CPU) at version >= 24.3.
mesa_ok() {
  local v
  v="$(dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null || true)"
  [ -n "$v" ] && dpkg --compare-versions "$v" ge 24.3
}
if command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi >/dev/null 2>&1; then
  log "NVIDIA driver found: no system renderer needed"
elif mesa_ok; then
  log "Mesa lavapipe $(dpkg-query -W -f='${Version}' mesa-vulkan-drivers) already installed"
elif [ -r /etc/os-release ]; then
  . /etc/os-release
  export DEBIAN_FRONTEND=noninteractive
  case "${VERSION_CODENAME:-}" in
    bookworm)
      # Debian 12's own Mesa (22.3) is too old; bookworm-backports has 25.x. Reuse the URIs of
      # the machine's own Debian source so mirrors and proxies keep working.
      src=/etc/apt/sources.list.d/bookworm-backports.sources
      if [ ! -f "$src" ]; then
        uris="$(awk '/^URIs:/ && $2 ~ /debian\/?$/ {print $2; exit}' /etc/apt/sources.list.d/debian.sources 2>/dev/null || true)"
        [ -n "$uris" ] || uris="$(awk '$1=="deb" && $3=="bookworm" {print $2; exit}' /etc/apt/sources.list 2>/dev/null || true)"
        [ -n "$uris" ] || uris="http://deb.debian.org/debian"
        log "adding bookworm-backports from $uris"
        printf 'Types: deb\nURIs: %s\nSuites: bookworm-backports\nComponents: main\nSigned-By: /usr/share/keyrings/debian-archive-keyring.gpg\n' "$uris" \
          | as_root tee "$src" >/dev/null
      fi
      as_root apt-get update -q
      as_root apt-get install -y -q -t bookworm-backports mesa-vulkan-drivers libvulkan1
      ;;
    *)
      as_root apt-get update -q
      as_root apt-get install -y -q mesa-vulkan-drivers libvulkan1
      ;;
  esac
  mesa_ok || { log "ERROR: Mesa >= 24.3 (lavapipe) could not be installed; SAPIEN cannot render"; exit 1; }
else
  log "WARNING: not a Debian system; install a Vulkan driver (Mesa >= 24.3 lavapipe or NVIDIA) yourself"
fi

# --- 2. Python environment ------------------------------------------------------------------
py="${PYTHON:-python3.11}"
command -v "$py" >/dev/null 2>&1 || py=python3
[ -x .venv/bin/python ] || { log "creating .venv with $py"; "$py" -m venv .venv; }
stamp=".venv/.roep-installed-$(cat requirements.txt pyproject.toml | sha1sum | cut -c1-12)"
if [ ! -f "$stamp" ]; then
  log "installing Python dependencies (first time: a few minutes)"
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -r requirements.txt
  .venv/bin/python -m pip install -q --no-deps -e .
  rm -f .venv/.roep-installed-*
  touch "$stamp"
else
  log ".venv up to date"
fi
