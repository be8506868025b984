"""The product's import graph: no circles anywhere, and the core's parts in the paper's order.

Every import counts, lazy ones inside functions and `TYPE_CHECKING` ones included: a circle that
only a deferred import keeps from failing is still a circle for the reader.
"""

import ast
from collections.abc import Iterable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("retina_gui", "hardware")
CORE = "retina_gui.core"

# What each part of the core may import from the rest of the core (retina_gui/core/__init__.py
# writes the same order down): calibration -> radiometry -> compensation -> HIL, never the reverse.
CORE_ALLOWED: dict[str, set[str]] = {
    "errors": set(),
    "storage": {"errors"},
    "preliminary": {"errors", "storage"},
    "design": {"errors", "storage", "preliminary"},
    "imaging": {"errors", "storage"},
    "calibration": {"errors", "storage", "preliminary", "imaging"},
    "radiometry": {"errors", "storage", "preliminary", "imaging", "calibration"},
    "compensation": {"errors", "storage", "preliminary", "imaging", "calibration", "radiometry"},
    "alignment": {"errors", "preliminary", "imaging", "calibration"},
    "centring": {"errors", "preliminary", "imaging", "calibration", "alignment"},
    "focusing": {"errors", "preliminary", "imaging", "calibration", "alignment"},
    "tolerance": {
        "errors",
        "storage",
        "preliminary",
        "design",
        "imaging",
        "calibration",
        "radiometry",
        "compensation",
        "alignment",
        "centring",
        "focusing",
    },
    "hil": {
        "errors",
        "storage",
        "preliminary",
        "imaging",
        "calibration",
        "radiometry",
        "compensation",
    },
}
# Sub-packages below the rest of their part: they import nothing else of it, the rest may use
# them. `hil.sky` (catalogue, attitudes, tracker, scoring) is what HIL's campaigns build on.
CORE_LOWER_SUBPARTS = ("hil.sky",)


def module_files(packages: Iterable[str] = PACKAGES) -> dict[str, Path]:
    """Dotted module name -> file, for every module of the given top-level packages."""
    modules = {}
    for package in packages:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join(parts)] = path
    return modules


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the modules of the product it imports (the most specific module named)."""

    def resolve(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for module, path in modules.items():
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        targets = []
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                targets += [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(parent + ([base] if base else []))
                for alias in node.names:
                    child = f"{base}.{alias.name}"
                    targets.append(child if child in modules else base)
        graph[module] = {t for t in map(resolve, targets) if t and t != module}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def core_unit(module: str) -> str | None:
    if not module.startswith(CORE + "."):
        return None
    return module[len(CORE) + 1 :].split(".")[0]


GRAPH = import_graph(module_files())


def test_no_import_circles():
    assert cycles(GRAPH) == []


def test_cycle_finder_finds_a_deferred_circle(tmp_path):
    a = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(a) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_imports_are_read_from_functions_and_type_checking_blocks(tmp_path):
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "one.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg.two import X\n"
    )
    (package / "two.py").write_text("def f():\n    from . import one\n")
    modules = {
        "pkg": package / "__init__.py",
        "pkg.one": package / "one.py",
        "pkg.two": package / "two.py",
    }
    assert cycles(import_graph(modules)) == [["pkg.one", "pkg.two"]]


def test_every_core_module_belongs_to_a_known_part():
    units = {core_unit(m) for m in GRAPH} - {None}
    assert units == set(CORE_ALLOWED), "add the new part to CORE_ALLOWED and core/__init__.py"


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if core_unit(m)))
def test_core_imports_follow_the_papers_order(module):
    unit = core_unit(module)
    wrong = {
        target
        for target in GRAPH[module]
        if core_unit(target) not in (None, unit) and core_unit(target) not in CORE_ALLOWED[unit]
    }
    assert not wrong, f"{module} ({unit}) may import only {sorted(CORE_ALLOWED[unit])}"


@pytest.mark.parametrize(
    "package", sorted(m for m, p in module_files().items() if p.name == "__init__.py")
)
def test_every_package_says_what_it_holds(package):
    doc = ast.get_docstring(ast.parse(module_files()[package].read_text()))
    assert doc and len(doc.split()) >= 5, f"{package}/__init__.py needs a docstring"
    if core_unit(package) and package.count(".") == 2:
        assert "May import" in doc, f"{package}: say which parts of the core it may import"


def lower_subpart(module: str) -> str | None:
    """The lower sub-package (CORE_LOWER_SUBPARTS) a core module belongs to, if any."""
    for sub in CORE_LOWER_SUBPARTS:
        prefix = f"{CORE}.{sub}"
        if module == prefix or module.startswith(prefix + "."):
            return prefix
    return None


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if lower_subpart(m)))
def test_a_lower_subpart_imports_nothing_else_of_its_part(module):
    part = f"{CORE}.{core_unit(module)}"
    wrong = {
        t for t in GRAPH[module] if (t == part or t.startswith(part + ".")) and not lower_subpart(t)
    }
    assert not wrong, f"{module} is below the rest of {part}: it may not import {sorted(wrong)}"


def test_every_lower_subpart_is_a_package():
    assert {lower_subpart(m) for m in GRAPH} - {None} == {
        f"{CORE}.{sub}" for sub in CORE_LOWER_SUBPARTS
    }


UI = "retina_gui.ui"
UI_SHARED = {"common"}  # beside the window shell's modules (app, main_window, panels, ...)


def ui_panel(module: str) -> str | None:
    """The panel package a UI module belongs to (None for the shell and `common`)."""
    if not module.startswith(UI + "."):
        return None
    first = module[len(UI) + 1 :].split(".")[0]
    is_package = (ROOT / "retina_gui" / "ui" / first).is_dir()
    return first if is_package and first not in UI_SHARED else None


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if ui_panel(m)))
def test_a_panel_imports_no_other_panel(module):
    others = {t for t in GRAPH[module] if ui_panel(t) not in (None, ui_panel(module))}
    assert not others, f"{module} uses another panel: move what they share to ui/common"


def test_common_and_the_shell_import_no_panel():
    shared = [m for m in GRAPH if m.startswith(UI + ".") and not ui_panel(m)]
    wrong = {m: sorted(t for t in GRAPH[m] if ui_panel(t)) for m in shared}
    assert not {m: t for m, t in wrong.items() if t}
