"""No import cycles between our modules, counting imports inside functions.

The import-linter contract ``acyclic_siblings`` (pyproject.toml, run by
``make lint``) checks the same at package level; this test names the
modules of a cycle and also runs in a plain ``pytest``.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

ROOTS = tuple(p for p in ("replay", "sim", "perception", "pipeline")
              if importlib.util.find_spec(p) is not None)  # fmt: skip


def import_cycles(graph: grimp.ImportGraph) -> list[list[str]]:
    """The strongly connected components of more than one module, each sorted (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    cycles: list[list[str]] = []
    for root in sorted(graph.modules):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child,
                                 iter(sorted(graph.find_modules_directly_imported_by(child)))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    cycles.append(sorted(component))
    return cycles


def _describe(graph: grimp.ImportGraph, cycle: list[str]) -> str:
    members = set(cycle)
    edges = []
    for importer in cycle:
        for imported in sorted(graph.find_modules_directly_imported_by(importer) & members):
            lines = graph.get_import_details(importer=importer, imported=imported)
            where = ", ".join(str(d["line_number"]) for d in lines)
            edges.append(f"  {importer} -> {imported} (line {where})")
    return "\n".join(edges)


def test_our_packages_have_no_import_cycle() -> None:
    graph = grimp.build_graph(*ROOTS, cache_dir=None)
    cycles = import_cycles(graph)
    assert not cycles, "import cycles (move the shared names to a module both sides import):\n" + (
        "\n".join(_describe(graph, c) for c in cycles))


def test_the_check_sees_a_cycle_through_a_function_level_import(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pkg = tmp_path / "cyclepkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "model.py").write_text("def read():\n    from cyclepkg.reader import load\n"
                                  "    return load()\n")  # fmt: skip
    (pkg / "reader.py").write_text("from cyclepkg.model import read\n\ndef load():\n"
                                   "    return read\n")  # fmt: skip
    (pkg / "leaf.py").write_text("import cyclepkg.model\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    graph = grimp.build_graph("cyclepkg", cache_dir=None)
    assert import_cycles(graph) == [["cyclepkg.model", "cyclepkg.reader"]]


def test_every_log_module_imports_first_in_a_fresh_interpreter() -> None:
    """No partial-initialisation error whichever module of the log layer is imported first
    (a cycle through a package ``__init__`` is not an edge of the graph above)."""
    graph = grimp.build_graph("replay", cache_dir=None)
    modules = sorted(m for m in graph.modules if m.startswith("replay.log"))  # + log_contents
    code = (
        "import importlib, sys\n"
        f"for name in {modules!r}:\n"
        "    for m in [m for m in sys.modules if m == 'replay' or m.startswith('replay.')]:\n"
        "        del sys.modules[m]\n"
        "    importlib.import_module(name)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
