"""Issue 13: the package's import graph has no cycle and the layers point one way."""

import importlib.util
from pathlib import Path

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "import_graph.py"


def load_graph():
    spec = importlib.util.spec_from_file_location("import_graph", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_no_import_cycle_and_control_does_not_import_analysis():
    graph = load_graph()
    findings = graph.report()
    assert findings == {"module_cycles": [], "package_cycles": [], "private_imports": [],
                        "control_imports_analysis": []}


def test_the_graph_finds_cycles_and_counts_imports_inside_functions():
    graph = load_graph()
    assert graph.cycles({("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")}) == [["a", "b", "c"]]
    assert graph.cycles({("a", "b"), ("b", "c")}) == []
    known = graph.modules()
    found = graph.imports(known)
    # run_scenario imports the controller inside the function: that import is counted
    assert any(a == "ropeclean_drake.scenarios.run" and b == "ropeclean_drake.control" for a, b, _ in found)
