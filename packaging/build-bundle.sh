#!/usr/bin/env bash
# Build the one-folder desktop bundle (dist/retina-workbench/: `retina` and `retina-gui`) from this
# checkout and run its smoke test. Usage: packaging/build-bundle.sh [--python PYTHON]
#   --python PYTHON  build with this interpreter's environment (it gets the `bundle` extra);
#                    by default a fresh virtual environment in build/bundle-venv.
set -euo pipefail
cd "$(dirname "$0")/.."
python=""
if [[ "${1:-}" == "--python" ]]; then
    python="$2"
elif [[ $# -gt 0 ]]; then
    echo "usage: packaging/build-bundle.sh [--python PYTHON]" >&2
    exit 2
fi
start=$(date +%s)
if [[ -z "$python" ]]; then
    rm -rf build/bundle-venv
    python3 -m venv build/bundle-venv
    python=build/bundle-venv/bin/python
    "$python" -m pip install --quiet --upgrade pip
fi
"$python" -m pip install --quiet ".[bundle]"
# reproducible: the same checkout and tools give the same files (no hash salt, fixed timestamps)
export PYTHONHASHSEED=0 SOURCE_DATE_EPOCH="$(git log -1 --format=%ct 2>/dev/null || echo 0)"
"$python" -m PyInstaller --noconfirm --clean --log-level WARN \
    --workpath build/bundle --distpath dist packaging/retina.spec
built=$(date +%s)
packaging/smoke-test.sh dist/retina-workbench
echo "bundle: dist/retina-workbench, $(du -sh dist/retina-workbench | cut -f1)," \
    "built in $((built - start)) s, smoke test $(($(date +%s) - built)) s"
