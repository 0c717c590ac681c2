"""The package's layout: the import-linter contracts of ``pyproject.toml`` (the layers point one way,
no cycle between the modules of a package) hold, and can fail; no module imports another's private
names; no module outgrows a reader."""

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PACKAGE = REPO / "ropeclean_drake"
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")

pytestmark = pytest.mark.skipif(not LINT_IMPORTS.exists(), reason="lint-imports (import-linter) is not installed")


def lint_imports(cwd: Path, *extra_path):
    env = {"PYTHONPATH": ":".join(str(p) for p in (cwd, *extra_path)), "PATH": "/usr/bin:/bin"}
    return subprocess.run([str(LINT_IMPORTS), "--no-cache"], cwd=cwd, capture_output=True, text=True, env=env)


def test_the_packages_contracts_are_kept():
    run = lint_imports(REPO)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "2 kept, 0 broken" in run.stdout


def test_the_contracts_catch_an_upward_import_and_a_cycle(tmp_path):
    """The same two kinds of contract on a small package with one upward import and one cycle."""
    pkg = tmp_path / "toy"
    (pkg / "low").mkdir(parents=True)
    (pkg / "high").mkdir()
    for init in (pkg, pkg / "low", pkg / "high"):
        (init / "__init__.py").write_text("")
    (pkg / "high" / "app.py").write_text("from ..low import a\n")
    (pkg / "low" / "a.py").write_text("from . import b\nfrom ..high import app\n")   # upward
    (pkg / "low" / "b.py").write_text("def f():\n    from . import a\n")           # a <-> b, inside a function
    (tmp_path / ".importlinter").write_text(textwrap.dedent("""
        [importlinter]
        root_package = toy
        [importlinter:contract:layers]
        name = layers
        type = layers
        layers =
            toy.high
            toy.low
        [importlinter:contract:cycles]
        name = cycles
        type = acyclic_siblings
        ancestors = toy
        """))
    run = lint_imports(tmp_path)
    assert run.returncode != 0
    assert "0 kept, 2 broken" in run.stdout, run.stdout


def private_imports() -> list:
    """(module, name) for every ``from X import _name`` of another module's private name."""
    found = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom):
                for alias in node.names:
                    if alias.name.startswith("_") and not alias.name.startswith("__"):
                        found.append((str(path.relative_to(REPO)), alias.name))
    return found


def test_no_private_name_is_imported_and_modules_stay_short():
    assert private_imports() == []
    long = {str(p.relative_to(REPO)): n for p in PACKAGE.rglob("*.py") if (n := len(p.read_text().splitlines())) > 400}
    assert long == {}
