"""Every Python name and source path the README mentions exists: a moved module fails here first.

Names are written in backticks as `retina_gui.x.y.name(args)`, or as a module followed by its
names: "`retina_gui.core.hil.scenes` (`star_field`, `moon_scene`)" or "in `retina_gui.core`:
`calibration.pipeline.calibrate_bench(...)`, ...".
"""

import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
TOP = ("retina_gui", "hardware")
CODE = re.compile(r"`([^`\n]+(?:\n[^`\n]+)?)`")
MODULE_NAME = re.compile(r"^(?:retina_gui|hardware)(?:\.\w+)+$")
# a module in backticks, then ": " or " (", then a run of backticked names
GROUP = re.compile(
    r"`((?:retina_gui|hardware)(?:\.\w+)+)`(?::\s+|\s+\()((?:`[^`]+`(?:,\s*|\s+and\s+)?)+)"
)
PATH = re.compile(r"(?<![\w/.<])((?:retina_gui|hardware)/[\w/.]+\w)")


def bare(reference: str) -> str:
    """`PixelicCompensator(calibration).apply -> X` -> `PixelicCompensator.apply`."""
    reference = reference.split("->")[0].strip()
    while re.search(r"\([^()]*\)", reference):
        reference = re.sub(r"\([^()]*\)", "", reference)
    return reference.strip()


def resolve(dotted: str) -> object:
    """Import the longest module prefix of `dotted`, then read the rest as attributes."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            target = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for attribute in parts[cut:]:
            target = getattr(target, attribute)
        return target
    raise ModuleNotFoundError(dotted)


def full_names() -> set[str]:
    names = set()
    for match in CODE.finditer(README):
        reference = bare(" ".join(match.group(1).split()))
        if reference.startswith(tuple(f"{t}." for t in TOP)) and MODULE_NAME.match(reference):
            names.add(reference)
    return names


def grouped_names() -> set[str]:
    names = set()
    for match in GROUP.finditer(README):
        for reference in re.findall(r"`([^`]+)`", match.group(2)):
            name = bare(" ".join(reference.split()))
            if re.fullmatch(r"\w+(?:\.\w+)*", name):
                names.add(f"{match.group(1)}.{name}")
    return names


NAMES = sorted(full_names() | grouped_names())
PATHS = sorted(set(PATH.findall(README)))


def test_the_readme_names_enough_to_be_checked():
    assert len(NAMES) > 60 and len(PATHS) > 8


@pytest.mark.parametrize("name", NAMES)
def test_readme_name_imports(name):
    resolve(name)


@pytest.mark.parametrize("path", PATHS)
def test_readme_path_exists(path):
    assert (ROOT / path).exists(), f"README mentions {path}, which is not in the tree"


def test_a_missing_name_is_caught():
    with pytest.raises(AttributeError):
        resolve("retina_gui.core.hil.scenes.no_such_function")
    with pytest.raises(ModuleNotFoundError):
        resolve("retina_gui_nowhere.core")
