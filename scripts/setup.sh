#!/usr/bin/env bash
# Create or refresh the project's virtual environment (.venv) and the one system library Open3D
# needs (libusb-1.0). Safe to run again: it only reinstalls when pyproject.toml changed.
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

[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
stamp="$VENV/.twinframe-installed"
want=$(sha256sum pyproject.toml | cut -c1-16)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "setup: installing twinframe and its dependencies into $VENV (first time takes a few minutes)" >&2
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check -e '.[test]'
  echo "$want" > "$stamp"
fi
