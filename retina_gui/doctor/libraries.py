"""Which shared libraries an ELF object needs and which of them this machine lacks.

The search follows glibc's dynamic loader: an object's DT_RPATH (when it has no DT_RUNPATH),
LD_LIBRARY_PATH, its DT_RUNPATH (`$ORIGIN` expanded), then the system directories (those of
/etc/ld.so.conf, which ld.so.cache indexes, and the default ones). A candidate of another ELF
class or machine is passed over, and a soname found once serves every object that needs it.
The result is tested against `ldd` on Qt's xcb plugin.
"""

from __future__ import annotations

import glob
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from retina_gui.doctor.elf import DynamicInfo, NotElfError, read_dynamic

LD_SO_CONF = Path("/etc/ld.so.conf")
DEFAULT_DIRS = ("/lib64", "/usr/lib64", "/lib", "/usr/lib")
MAX_CONF_DEPTH = 8  # nested `include` lines

# The Debian/Ubuntu package of each system library Qt's xcb plugin and its Qt libraries need
DEBIAN_PACKAGES: dict[str, str] = {
    "libxcb.so.1": "libxcb1",
    "libxcb-cursor.so.0": "libxcb-cursor0",
    "libxcb-glx.so.0": "libxcb-glx0",
    "libxcb-icccm.so.4": "libxcb-icccm4",
    "libxcb-image.so.0": "libxcb-image0",
    "libxcb-keysyms.so.1": "libxcb-keysyms1",
    "libxcb-randr.so.0": "libxcb-randr0",
    "libxcb-render.so.0": "libxcb-render0",
    "libxcb-render-util.so.0": "libxcb-render-util0",
    "libxcb-shape.so.0": "libxcb-shape0",
    "libxcb-shm.so.0": "libxcb-shm0",
    "libxcb-sync.so.1": "libxcb-sync1",
    "libxcb-util.so.1": "libxcb-util1",
    "libxcb-xfixes.so.0": "libxcb-xfixes0",
    "libxcb-xinput.so.0": "libxcb-xinput0",
    "libxcb-xkb.so.1": "libxcb-xkb1",
    "libX11.so.6": "libx11-6",
    "libX11-xcb.so.1": "libx11-xcb1",
    "libXau.so.6": "libxau6",
    "libXdmcp.so.6": "libxdmcp6",
    "libxkbcommon.so.0": "libxkbcommon0",
    "libxkbcommon-x11.so.0": "libxkbcommon-x11-0",
    "libGL.so.1": "libgl1",
    "libGLX.so.0": "libglx0",
    "libGLdispatch.so.0": "libglvnd0",
    "libOpenGL.so.0": "libopengl0",
    "libEGL.so.1": "libegl1",
    "libfontconfig.so.1": "libfontconfig1",
    "libfreetype.so.6": "libfreetype6",
    "libglib-2.0.so.0": "libglib2.0-0",
    "libgthread-2.0.so.0": "libglib2.0-0",
    "libdbus-1.so.3": "libdbus-1-3",
    "libz.so.1": "zlib1g",
    "libpng16.so.16": "libpng16-16",
    "libexpat.so.1": "libexpat1",
    "libbrotlidec.so.1": "libbrotli1",
    "libbsd.so.0": "libbsd0",
    "libstdc++.so.6": "libstdc++6",
    "libgcc_s.so.1": "libgcc-s1",
}


@dataclass
class Resolution:
    """Each soname found (its path) and each one missing (the objects that need it)."""

    found: dict[str, Path] = field(default_factory=dict)
    missing: dict[str, list[str]] = field(default_factory=dict)


def system_dirs(conf: Path = LD_SO_CONF) -> list[Path]:
    """The directories of ld.so.conf (its `include` globs followed) and then the default ones."""
    found: list[Path] = []
    _read_conf(conf, found, 0)
    found += [Path(d) for d in DEFAULT_DIRS]
    return list(dict.fromkeys(found))


def _read_conf(conf: Path, found: list[Path], depth: int) -> None:
    try:
        lines = conf.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return
    for line in lines:
        words = line.split("#", 1)[0].split(None, 1)
        if len(words) == 2 and words[0] == "include" and depth < MAX_CONF_DEPTH:
            for included in sorted(glob.glob(str(conf.parent / words[1].strip()))):
                _read_conf(Path(included), found, depth + 1)
        elif words and words[0].startswith("/"):
            found.append(Path(" ".join(words)))


def library_path_env() -> list[Path]:
    """LD_LIBRARY_PATH's directories (an empty entry is the working directory, as for ld.so)."""
    value = os.environ.get("LD_LIBRARY_PATH", "")
    return [Path(part or ".") for part in value.replace(";", ":").split(":")] if value else []


def resolve(
    root: Path,
    search: Sequence[Path] | None = None,
    library_path: Sequence[Path] | None = None,
) -> Resolution:
    """Every library `root` needs, directly or through another, found as the loader finds it;
    `search` replaces the system directories and `library_path` LD_LIBRARY_PATH."""
    system = list(search) if search is not None else system_dirs()
    env = list(library_path) if library_path is not None else library_path_env()
    first = read_dynamic(root)
    result = Resolution()
    queue: list[tuple[Path, DynamicInfo]] = [(root, first)]
    while queue:
        path, info = queue.pop(0)
        for soname in info.needed:
            if soname in result.found:
                continue
            if soname in result.missing:
                result.missing[soname].append(path.name)
                continue
            hit = _find(soname, path, info, first, system, env)
            if hit is None:
                result.missing[soname] = [path.name]
            else:
                result.found[soname] = hit[0]
                queue.append(hit)
    return result


def _find(
    soname: str,
    needer: Path,
    info: DynamicInfo,
    first: DynamicInfo,
    system: list[Path],
    env: list[Path],
) -> tuple[Path, DynamicInfo] | None:
    origin = str(needer.parent)

    def expand(entries: Sequence[str]) -> list[Path]:
        return [Path(e.replace("${ORIGIN}", origin).replace("$ORIGIN", origin)) for e in entries]

    if "/" in soname:
        candidates = [Path(soname)]
    else:
        rpath = [] if info.runpath else expand(info.rpath)
        dirs = [*rpath, *env, *expand(info.runpath), *system]
        candidates = [d / soname for d in dirs]
    for candidate in candidates:
        if not candidate.is_file():
            continue
        try:
            found = read_dynamic(candidate)
        except (NotElfError, OSError):
            continue
        if (found.elf_class, found.machine) == (first.elf_class, first.machine):
            return candidate, found
    return None


def install_hint(sonames: Sequence[str]) -> str:
    """The command that installs the Debian/Ubuntu packages of `sonames`, and how to find the
    package of a library this table does not know."""
    packages = sorted({DEBIAN_PACKAGES[s] for s in sonames if s in DEBIAN_PACKAGES})
    unknown = [s for s in sonames if s not in DEBIAN_PACKAGES]
    parts = [f"sudo apt-get install {' '.join(packages)}"] if packages else []
    if unknown:
        parts.append(
            f"find the package of {', '.join(unknown)} (Debian/Ubuntu: apt-file search NAME; "
            "Fedora: dnf provides '*/NAME')"
        )
    return "; ".join(parts)
