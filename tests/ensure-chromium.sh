#!/bin/sh
# Debian's Chromium for the browser tests, installed only where it is missing. Playwright drives
# it through executable_path (/usr/bin/chromium) and never downloads a browser of its own, so the
# tests work on a machine without internet access beyond the distribution's package mirror.
set -e
if command -v chromium >/dev/null 2>&1; then
    exit 0
fi
if [ "$(id -u)" -eq 0 ]; then
    sudo=""
else
    sudo="sudo"
fi
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq chromium >/dev/null
command -v chromium
