"""The desktop bundle's build pieces: its entry point, its pinned builder, and a smoke test that
fails on a broken bundle (CI builds the real bundle and runs the same smoke test on it)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from retina_gui import __version__

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "packaging" / "smoke-test.sh"

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

PNG = "import sys; open(sys.argv[sys.argv.index('--screenshot') + 1], 'wb').write(b'p' * 30000)"


def fake_bundle(directory: Path, version: str = "0.1.0", ok: str = "true", log: str = "") -> Path:
    """Executables that answer the smoke test as a sound bundle would, or as told."""
    directory.mkdir()
    scripts = {
        "retina": f"""if [ "$1" = --version ]; then echo "retina {version}"; exit 0; fi
echo '{{"ok": {ok}, "devices": []}}'""",
        "retina-gui": f"""echo "{log}" >&2
exec {sys.executable} -c "{PNG}" "$@" """,
    }
    for name, body in scripts.items():
        path = directory / name
        path.write_text("#!/usr/bin/env bash\n" + body + "\n")
        path.chmod(0o755)
    return directory


def smoke(bundle: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(SMOKE), str(bundle)], capture_output=True, text=True)


def test_the_smoke_test_passes_a_sound_bundle(tmp_path):
    result = smoke(fake_bundle(tmp_path / "bundle"))
    assert result.returncode == 0, result.stderr
    assert result.stdout.count("ok: ") == 4


@pytest.mark.parametrize(
    "broken, says",
    [
        ({"version": "x"}, "retina --version printed"),
        ({"ok": "false"}, "the self-test did not pass"),
        ({"log": "panel lenses failed to import"}, "logged the errors above"),
    ],
)
def test_the_smoke_test_fails_a_broken_bundle(tmp_path, broken, says):
    result = smoke(fake_bundle(tmp_path / "bundle", **broken))
    assert result.returncode != 0 and says in result.stderr


def test_the_entry_point_is_the_command_line_unless_named_retina_gui():
    result = subprocess.run(
        [sys.executable, str(ROOT / "packaging" / "bundle_main.py"), "--version"],
        capture_output=True,
        text=True,
        env={**os.environ, "XDG_CACHE_HOME": "/nonexistent-cache"},
    )
    assert result.stdout == f"retina {__version__}\n", result.stderr


def test_the_bundle_builder_is_pinned():
    extra = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    (requirement,) = extra["optional-dependencies"]["bundle"]
    assert requirement.startswith("pyinstaller==")
