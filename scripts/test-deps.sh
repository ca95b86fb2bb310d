#!/usr/bin/env bash
# The Debian packages some tests use, installed if missing: chromium (the report.html screenshot
# test) and xvfb + xauth (the `slam2d run --view` test). Best effort: where apt-get cannot install
# them (no root, no network), this says so in one line and those tests skip with a loud message.
if command -v chromium >/dev/null 2>&1 && command -v Xvfb >/dev/null 2>&1; then
    exit 0
fi
sudo=""
if [ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null 2>&1; then
    sudo="sudo -n"
fi
if ! { $sudo apt-get update -qq && DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq chromium xvfb xauth; } >/dev/null 2>&1; then
    echo "scripts/test-deps.sh: could not install chromium, xvfb, xauth with apt-get: their tests will skip" >&2
fi
exit 0
