#!/usr/bin/env bash
# Smoke test of a built bundle: its version, a self-test of the simulated bench, and the GUI's
# panels rendered offscreen (each must import: a panel that fails shows as an error page).
# Usage: packaging/smoke-test.sh BUNDLE_DIR
set -euo pipefail
bundle="$1"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail() { echo "smoke test FAILED: $*" >&2; exit 1; }

version=$("$bundle/retina" --version) || fail "retina --version exited non-zero"
[[ "$version" =~ ^retina\ [0-9]+\.[0-9]+ ]] || fail "retina --version printed '$version'"
echo "ok: $version"

"$bundle/retina" bench selftest --bench sim --json > "$work/selftest.json" ||
    fail "retina bench selftest --bench sim exited non-zero: $(cat "$work/selftest.json")"
grep -q '"ok": true' "$work/selftest.json" || fail "the self-test did not pass"
echo "ok: retina bench selftest --bench sim"

# the alignment panel measures the dot grid on the traced twin (the design's lenses, the glass
# catalogue); the campaign panel runs a short campaign: TIFF frames, the star catalogue, the tracker
for panel in alignment campaign; do
    QT_QPA_PLATFORM=offscreen "$bundle/retina-gui" --panel "$panel" \
        --screenshot "$work/$panel.png" 2> "$work/$panel.log" ||
        fail "retina-gui --screenshot --panel $panel exited non-zero: $(cat "$work/$panel.log")"
    if grep -E "failed to import|Traceback|Unexpected" "$work/$panel.log"; then
        fail "retina-gui --panel $panel logged the errors above"
    fi
    [[ $(stat -c %s "$work/$panel.png") -gt 20000 ]] || fail "the $panel screenshot is empty"
    echo "ok: retina-gui --screenshot --panel $panel"
done
