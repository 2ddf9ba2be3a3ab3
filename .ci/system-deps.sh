#!/usr/bin/env bash
# System packages the test suite needs beyond Python: the real-viewer test
# (tests/replay/test_viewer_screenshot.py) runs the Rerun viewer in Xvfb on Mesa's
# lavapipe software Vulkan; the report test (tests/replay/test_report_browser.py) opens
# the report page in headless Chromium. Installed with apt-get when missing (root only);
# without them those tests skip and say why.
set -euo pipefail
if command -v Xvfb >/dev/null 2>&1 && [ -e /usr/share/vulkan/icd.d/lvp_icd.x86_64.json ] \
    && command -v import >/dev/null 2>&1 && command -v chromium >/dev/null 2>&1; then
    exit 0
fi
if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    export DEBIAN_FRONTEND=noninteractive
    echo "installing Xvfb + Mesa lavapipe (viewer test) and Chromium (report test) (apt-get)" >&2
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends \
        xvfb mesa-vulkan-drivers libvulkan1 x11-apps imagemagick chromium >/dev/null
else
    echo "system-deps: Xvfb/lavapipe/Chromium missing and apt-get unavailable: the viewer" \
         "and report-browser tests will skip" >&2
fi
