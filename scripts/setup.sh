#!/usr/bin/env bash
# Create or refresh the project's virtual environment (.venv) and the one system library Open3D
# needs (libusb-1.0), plus Debian's chromium for the browser tests. Safe to run again: it only
# reinstalls when pyproject.toml changed.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
VENV=${VENV:-.venv}

# Another apt-get or unattended-upgrades may hold the package lock: wait for it (apt's own
# DPkg::Lock::Timeout, for the dpkg and the lists locks) instead of failing at once.
APT_LOCK_TIMEOUT_S=${APT_LOCK_TIMEOUT_S:-600}
apt_install() {
  local sudo=$1; shift
  local opts=(-o "DPkg::Lock::Timeout=$APT_LOCK_TIMEOUT_S")
  $sudo apt-get "${opts[@]}" update -qq >/dev/null &&
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get "${opts[@]}" install -y -qq "$@" >/dev/null
}

# grep without -q: with pipefail, -q exits at the first match and ldconfig's SIGPIPE would read as "missing"
if ! ldconfig -p 2>/dev/null | grep 'libusb-1.0.so.0' >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "setup: installing libusb-1.0-0 (needed by Open3D; waits up to ${APT_LOCK_TIMEOUT_S} s for the apt lock)" >&2
    apt_install "" libusb-1.0-0
  elif command -v sudo >/dev/null && command -v apt-get >/dev/null; then
    echo "setup: installing libusb-1.0-0 with sudo (needed by Open3D; waits up to ${APT_LOCK_TIMEOUT_S} s for the apt lock)" >&2
    apt_install sudo libusb-1.0-0
  else
    echo "setup: Open3D needs libusb-1.0; install it (Debian/Ubuntu: apt-get install libusb-1.0-0, macOS: brew install libusb) and run again" >&2
    exit 1
  fi
fi

# The browser tests drive Debian's own Chromium (no browser downloads); install it once when missing.
if ! command -v chromium >/dev/null && command -v apt-get >/dev/null; then
  if [ "$(id -u)" = 0 ]; then
    echo "setup: installing chromium (the browser tests use it headless)" >&2
    apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null \
      || echo "setup: chromium could not be installed; the browser tests will be skipped" >&2
  elif command -v sudo >/dev/null && sudo -n true 2>/dev/null; then
    echo "setup: installing chromium with sudo (the browser tests use it headless)" >&2
    sudo apt-get update -qq >/dev/null && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null \
      || echo "setup: chromium could not be installed; the browser tests will be skipped" >&2
  else
    echo "setup: the browser tests need chromium (Debian/Ubuntu: apt-get install chromium); they are skipped without it" >&2
  fi
fi

[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
stamp="$VENV/.twinframe-installed"
want=$(sha256sum pyproject.toml | cut -c1-16)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "setup: installing twinframe and its dependencies into $VENV (first time takes a few minutes)" >&2
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check -e '.[test]'
  echo "$want" > "$stamp"
fi
