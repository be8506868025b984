"""The layering rules of ARCHITECTURE.md: a headless core, a hardware layer below the product."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
QT_MODULES = {"PySide6", "pyqtgraph", "PyQt5", "PyQt6", "qtpy", "shiboken6"}


def imported_roots(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    roots = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            roots.add(node.module.split(".")[0])
    return roots


def python_files(package: str) -> list[Path]:
    files = sorted((ROOT / package).rglob("*.py"))
    assert files, f"no Python files under {package}"
    return files


@pytest.mark.parametrize("path", python_files("retina_gui/core"), ids=lambda p: p.name)
def test_core_imports_no_qt(path):
    assert not imported_roots(path) & QT_MODULES


@pytest.mark.parametrize("path", python_files("hardware"), ids=lambda p: p.name)
def test_hardware_imports_nothing_from_retina_gui(path):
    assert "retina_gui" not in imported_roots(path)


def test_importing_core_loads_no_qt():
    import subprocess
    import sys

    code = (
        "import importlib, pkgutil, sys, retina_gui.core as c\n"
        "for m in pkgutil.walk_packages(c.__path__, 'retina_gui.core.'):\n"
        "    importlib.import_module(m.name)\n"
        f"bad = [m for m in sys.modules if m.split('.')[0] in {sorted(QT_MODULES)!r}]\n"
        "print(bad); sys.exit(1 if bad else 0)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
