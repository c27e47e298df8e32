#!/usr/bin/env bash
# The system packages the tests need beyond Python's: Debian's Chromium, which the browser tests
# drive headless through Playwright at /usr/bin/chromium (never a browser downloaded by a test tool).
# CHROMIUM_PATH names another place to look for it (the tests of this script use it).
set -euo pipefail
if [ ! -x "${CHROMIUM_PATH:-/usr/bin/chromium}" ]; then
  echo "installing Debian's chromium for the browser tests" >&2
  if [ "$(id -u)" -eq 0 ]; then apt=(apt-get); else apt=(sudo apt-get); fi
  "${apt[@]}" update -qq
  DEBIAN_FRONTEND=noninteractive "${apt[@]}" install -y -qq chromium >/dev/null
fi
