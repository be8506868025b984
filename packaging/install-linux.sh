#!/usr/bin/env bash
# Installs the RETINA workbench's Linux integration and says each change before making it:
#   for you (no root): the desktop entry, its icon and the AppStream metadata under
#     ${XDG_DATA_HOME:-~/.local/share};
#   with sudo (the only part that needs root): the udev rules as
#     /etc/udev/rules.d/70-retina-workbench.rules, the group plugdev if it is missing, you in
#     the groups plugdev (the rules' devices), dialout (serial probes) and video (UVC cameras),
#     and udev told to apply the rules to the devices already plugged in.
# Run it as yourself, not under sudo. Log out and in afterwards for the groups to count.
#
# Usage: packaging/install-linux.sh [--dry-run] [--no-rules]
#   --dry-run   say what would change and change nothing
#   --no-rules  the desktop entry, icon and metadata only (no sudo)
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
data="${XDG_DATA_HOME:-$HOME/.local/share}"
rules="/etc/udev/rules.d/70-retina-workbench.rules"
metainfo="io.github.retina_workbench.workbench.metainfo.xml"
groups=(plugdev dialout video)
dry_run=0
with_rules=1

for arg in "$@"; do
    case "$arg" in
        --dry-run) dry_run=1 ;;
        --no-rules) with_rules=0 ;;
        -h | --help) sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "install-linux.sh: unknown option $arg (see --help)" >&2; exit 2 ;;
    esac
done
if [[ -n "${SUDO_USER:-}" && $EUID -eq 0 ]]; then
    echo "install-linux.sh: run it as yourself, not under sudo: it asks sudo for the rules only" >&2
    exit 2
fi
user="$(id -un)"

run() {  # say a change, then make it (unless --dry-run)
    echo "  $*"
    if [[ $dry_run -eq 0 ]]; then "$@"; fi
}

as_root() {
    if [[ $EUID -eq 0 ]]; then run "$@"; else run sudo "$@"; fi
}

echo "For $user, under $data:"
run install -D -m 644 "$here/retina-gui.desktop" "$data/applications/retina-gui.desktop"
run install -D -m 644 "$here/retina-workbench.svg" \
    "$data/icons/hicolor/scalable/apps/retina-workbench.svg"
run install -D -m 644 "$here/$metainfo" "$data/metainfo/$metainfo"
if command -v update-desktop-database >/dev/null; then
    run update-desktop-database "$data/applications"
fi

if [[ $with_rules -eq 1 ]]; then
    echo "As root (sudo):"
    if ! getent group plugdev >/dev/null; then
        as_root groupadd --system plugdev
    fi
    as_root install -D -m 644 "$here/udev/70-retina-workbench.rules" "$rules"
    missing=()
    for group in "${groups[@]}"; do
        if ! id -nG "$user" | tr ' ' '\n' | grep -qx "$group"; then missing+=("$group"); fi
    done
    if [[ ${#missing[@]} -gt 0 ]]; then
        as_root usermod -a -G "$(IFS=,; echo "${missing[*]}")" "$user"
    fi
    if command -v udevadm >/dev/null; then
        as_root udevadm control --reload-rules
        as_root udevadm trigger --subsystem-match=usb --subsystem-match=tty
    else
        echo "  (no udevadm here: the rules apply from the next boot or plug-in)"
    fi
    if [[ ${#missing[@]} -gt 0 ]]; then
        echo "Log out and in again: the new groups (${missing[*]}) count from your next login."
    fi
fi
if [[ $dry_run -eq 1 ]]; then echo "(dry run: nothing was changed)"; fi
echo "Then check the machine with: retina doctor --bench YOUR-PROFILE"
