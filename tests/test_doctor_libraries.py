"""The xcb plugin's libraries as the dynamic loader finds them, and the packages of those missing.

The hiding test puts every library the plugin really resolves on this machine into a directory
of links, leaves out two xcb libraries, and searches that directory instead of the system's:
the check must name exactly what is missing there, with its Debian/Ubuntu packages.
"""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from retina_gui.doctor.elf import NotElfError, read_dynamic
from retina_gui.doctor.libraries import install_hint, resolve, system_dirs
from retina_gui.doctor.qt import plugin_check, xcb_plugin

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="Qt's xcb plugin is Linux's")
HIDDEN = {"libxcb-icccm.so.4", "libxcb-keysyms.so.1"}


@pytest.fixture(scope="module")
def plugin():
    return xcb_plugin()


@pytest.fixture(autouse=True)
def no_loader_path(monkeypatch):
    monkeypatch.delenv("LD_LIBRARY_PATH", raising=False)


def test_the_plugin_needs_the_xcb_libraries_qt_documents(plugin):
    info = read_dynamic(plugin)
    assert HIDDEN | {"libxcb-cursor.so.0", "libxkbcommon-x11.so.0"} <= set(info.needed)
    assert info.runpath == ("$ORIGIN/../../lib",)  # Qt's own libraries, beside the plugins
    assert info.elf_class == 2


@pytest.mark.skipif(shutil.which("ldd") is None, reason="no ldd")
def test_the_search_finds_what_ldd_finds(plugin):
    listed = subprocess.run(["ldd", str(plugin)], capture_output=True, text=True).stdout
    ldd, apart = {}, set()  # ldd lists the vDSO and the loader itself without "=>"
    for line in listed.splitlines():
        if "=>" in line:
            soname, target = line.split("=>")
            ldd[soname.strip()] = target.split("(")[0].strip()
        elif line.strip():
            apart.add(os.path.basename(line.split()[0]))
    resolution = resolve(plugin)
    found = {s: os.path.realpath(t) for s, t in ldd.items() if t != "not found"}
    ours = {s: os.path.realpath(p) for s, p in resolution.found.items() if s not in apart}
    assert len(found) > 20 and found == ours
    assert sorted(s for s, t in ldd.items() if t == "not found") == sorted(resolution.missing)


def test_hidden_xcb_libraries_are_named_with_their_packages(plugin, tmp_path):
    real = resolve(plugin)
    qt_libs = plugin.parents[2]
    sandbox = tmp_path / "lib"
    sandbox.mkdir()
    for soname, path in real.found.items():
        if soname not in HIDDEN and qt_libs not in Path(os.path.normpath(path)).parents:
            (sandbox / soname).symlink_to(path)
    check = plugin_check(True, plugin, search=[sandbox])
    missing = sorted(HIDDEN | set(real.missing))  # and whatever this machine lacks already
    assert check.status == "fail" and check.needed
    named = re.findall(r"(\S+\.so\.\d+) \(needed by ([^)]+)\)", check.detail)
    assert sorted(soname for soname, _ in named) == missing
    assert dict(named)["libxcb-icccm.so.4"].startswith("libqxcb.so")
    assert check.fix == install_hint(missing)
    assert re.fullmatch(r"sudo apt-get install [\w.+ -]+", check.fix.split(";")[0])
    assert {"libxcb-icccm4", "libxcb-keysyms1"} <= set(check.fix.split(";")[0].split()[3:])
    found_there = resolve(plugin, search=[sandbox]).found
    places = {Path(os.path.normpath(p)).parent for p in found_there.values()}
    assert places == {sandbox, qt_libs / "lib"}  # nothing from the system directories


def test_a_sandbox_with_everything_there_is_what_this_machine_has(plugin, tmp_path):
    real = resolve(plugin)
    for soname, path in real.found.items():
        (tmp_path / soname).symlink_to(path)
    check = plugin_check(False, plugin, search=[tmp_path])
    assert check.status == ("warn" if real.missing else "ok")
    assert check.fix == (install_hint(sorted(real.missing)) if real.missing else "")


def test_an_unknown_soname_says_how_to_find_its_package():
    hint = install_hint(["libxcb-cursor.so.0", "libfoo.so.3"])
    assert hint.startswith("sudo apt-get install libxcb-cursor0; find the package of libfoo.so.3")


def test_not_an_elf_file_is_refused(tmp_path):
    (tmp_path / "empty.so").write_bytes(b"")
    (tmp_path / "text.so").write_text("INPUT(-lfoo)\n" * 10)  # a linker script, not a library
    for name in ("empty.so", "text.so"):
        with pytest.raises(NotElfError):
            read_dynamic(tmp_path / name)


def test_ld_so_conf_includes_are_followed(tmp_path):
    (tmp_path / "conf.d").mkdir()
    (tmp_path / "conf.d" / "a.conf").write_text("# multiarch\n/opt/a/lib\n")
    (tmp_path / "ld.so.conf").write_text(f"include {tmp_path}/conf.d/*.conf\n/opt/b/lib # b\n")
    dirs = [str(d) for d in system_dirs(tmp_path / "ld.so.conf")]
    assert dirs[:2] == ["/opt/a/lib", "/opt/b/lib"]
    assert dirs[2:] == ["/lib64", "/usr/lib64", "/lib", "/usr/lib"]


ROOT_ONLY = "needs root, unshare and hard links into the system library directory"
IN_NAMESPACE = """
import ctypes, json, sys
from retina_gui.doctor.qt import plugin_check
try:
    ctypes.CDLL(sys.argv[1])
    loader = ""
except OSError as error:
    loader = str(error)
print(json.dumps({"loader": loader, "check": plugin_check(True).as_dict()}))
"""


def test_without_them_on_the_system_the_loader_fails_and_the_check_names_them(plugin, tmp_path):
    """The system's library directory replaced, in a private mount namespace, by a view
    without the two libraries: the real loader cannot open the plugin, the check names both."""
    found = resolve(plugin).found
    if os.geteuid() != 0 or not shutil.which("unshare") or not set(found) >= HIDDEN:
        pytest.skip(ROOT_ONLY)
    libdir = Path(os.path.realpath(found["libxcb-icccm.so.4"])).parent
    view = tmp_path / "view"
    if subprocess.run(["cp", "-al", str(libdir), str(view)], capture_output=True).returncode:
        pytest.skip(ROOT_ONLY)
    for soname in HIDDEN:
        for link in view.glob(soname + "*"):
            link.unlink()
    script = f'mount --bind "{view}" "{libdir}" && exec "$0" -c "$1" "$2"'
    done = subprocess.run(
        ["unshare", "-m", "sh", "-c", script, sys.executable, IN_NAMESPACE, str(plugin)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    if done.returncode and "mount" in done.stderr:
        pytest.skip(ROOT_ONLY)
    result = json.loads(done.stdout)
    assert re.search(r"libxcb-(icccm\.so\.4|keysyms\.so\.1): cannot open", result["loader"])
    check = result["check"]
    assert check["status"] == "fail"
    assert check["fix"].startswith("sudo apt-get install libxcb-icccm4 libxcb-keysyms1")
