"""The package's import graph: cycles between modules and between sub-packages, imports of another
module's private names, and what ``control`` imports from ``analysis``. Imports inside functions
count. ``python scripts/import_graph.py`` prints the findings; exit status 1 if any."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

PACKAGE = "ropeclean_drake"
ROOT = Path(__file__).resolve().parent.parent / PACKAGE


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict:
    return {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _resolve(current: str, is_package: bool, level: int, target: str | None) -> str:
    base = current.split(".")
    if not is_package:
        base = base[:-1]
    if level > 1:
        base = base[:len(base) - (level - 1)]
    return ".".join(base + ([target] if target else []))


def imports(known: dict):
    """[(importer, imported module, names)] for every import of the package, at any depth."""
    out = []
    for name, path in known.items():
        tree = ast.parse(path.read_text(), str(path))
        is_package = path.name == "__init__.py"
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.startswith(PACKAGE):
                        out.append((name, alias.name, []))
            elif isinstance(node, ast.ImportFrom):
                target = _resolve(name, is_package, node.level, node.module) if node.level else node.module
                if not target or not target.startswith(PACKAGE):
                    continue
                for alias in node.names:       # "from pkg import module" imports the module
                    sub = f"{target}.{alias.name}"
                    if sub in known:
                        out.append((name, sub, []))
                    else:
                        out.append((name, target, [alias.name]))
    return out


def cycles(edges) -> list:
    """Strongly connected components with more than one node (Tarjan)."""
    graph = {}
    for a, b in edges:
        if a != b:
            graph.setdefault(a, set()).add(b)
            graph.setdefault(b, set())
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    sys.setrecursionlimit(10000)
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def subpackage(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 else module


def report() -> dict:
    known = modules()
    found = imports(known)
    module_edges = {(a, b) for a, b, _ in found if b in known}
    # a package imports its own modules (``__init__`` re-exports): not a dependency between packages
    package_edges = {(subpackage(a), subpackage(b)) for a, b in module_edges
                     if subpackage(a) != subpackage(b)}
    private = sorted({(a, b, n) for a, b, names in found for n in names
                      if n.startswith("_") and not n.startswith("__") and a != b})
    private += sorted({(a, b, "") for a, b, _ in found if b.rsplit(".", 1)[-1].startswith("_")
                       and not b.endswith("__main__")})
    control_analysis = sorted({(a, b) for a, b in module_edges
                               if a.startswith(f"{PACKAGE}.control") and b.startswith(f"{PACKAGE}.analysis")})
    return {"module_cycles": cycles(module_edges), "package_cycles": cycles(package_edges),
            "private_imports": private, "control_imports_analysis": control_analysis}


def main() -> int:
    findings = report()
    bad = False
    for key, items in findings.items():
        print(f"{key}: {len(items)}")
        for item in items:
            print("   ", item)
        bad = bad or bool(items)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
