#!/usr/bin/env bash
# Debian's headless Chromium and its WebDriver, for tests/test_annotate_browser.py. Idempotent:
# does nothing when both are installed. Needs root (CI and the development machines run as root).
set -euo pipefail
if command -v chromium >/dev/null 2>&1 && command -v chromedriver >/dev/null 2>&1; then
    exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends chromium chromium-driver >/dev/null
command -v chromium >/dev/null && command -v chromedriver >/dev/null
echo "installed $(chromium --version 2>/dev/null | head -n1)"
