"""The import graph of src/mfgait: no circles between modules, and layers import downward only.

Every ``import`` / ``from ... import`` statement counts, wherever it stands (module level, inside a function,
under ``if TYPE_CHECKING``): an import inside a function that closes a circle is still a circle, only hidden
until that function runs. The layers and what each may import are read from the table in
docs/ARCHITECTURE.md, so the document and the code cannot drift apart silently.

The checker is hand-written (the standard library's ``ast``) rather than ``grimp``/``import-linter``: it is
small, needs no extra dependency, and reads the layer contract from the document itself.
"""

from __future__ import annotations

import ast
import re
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
ARCHITECTURE = ROOT / "docs" / "ARCHITECTURE.md"


def module_files() -> dict[str, Path]:
    """Module name -> file, for every module and package of src/mfgait."""
    out = {}
    for f in sorted((SRC / "mfgait").rglob("*.py")):
        parts = list(f.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def imports_of(name: str, path: Path, modules: set[str]) -> list[tuple[str, int]]:
    """The mfgait modules ``name`` imports, with the line of each statement (``from pkg import sub`` is an
    import of the submodule when ``pkg.sub`` is a module, else of ``pkg``)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_pkg = path.name == "__init__.py"
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names if a.name.split(".")[0] == "mfgait"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "mfgait":
                continue
            for a in node.names:
                sub = f"{mod}.{a.name}"
                out.append((sub if sub in modules else mod, node.lineno))
    return [(m, line) for m, line in out if m in modules]


def import_graph() -> dict[str, dict[str, int]]:
    files = module_files()
    graph: dict[str, dict[str, int]] = defaultdict(dict)
    for name, path in files.items():
        for target, line in imports_of(name, path, set(files)):
            if target != name:
                graph[name].setdefault(target, line)
    return graph


def circles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out = []
    nodes = sorted(set(graph) | {t for ts in graph.values() for t in ts})
    counter = 0
    for root in nodes:
        if root in index:
            continue
        work = [(root, iter(sorted(graph.get(root, {}))))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, {})))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def layer_table() -> tuple[list[tuple[list[str], str]], set[str]]:
    """The rows of the layer table of docs/ARCHITECTURE.md as ([module prefixes], may-import text), top row
    first, and the shared modules (the row whose may-import says every layer may import it)."""
    rows, shared = [], set()
    in_table = False
    for line in ARCHITECTURE.read_text().splitlines():
        if line.startswith("| layer |"):
            in_table = True
            continue
        if in_table and not line.startswith("|"):
            break
        if not in_table or set(line) <= set("|- "):
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        names = re.findall(r"`(mfgait(?:\.\w+)*)`", cells[0])
        if "every layer may import" in cells[-1]:
            shared |= set(names)
        else:
            rows.append((names, cells[-1]))
    return rows, shared


def layer_of(module: str, rows: list[tuple[list[str], str]], shared: set[str]) -> str | None:
    """The layer (its first module prefix) of ``module``: the row naming the longest prefix of it."""
    best, best_len = None, -1
    for names, _ in rows:
        for n in names:
            if (module == n or module.startswith(n + ".")) and len(n) > best_len:
                best, best_len = names[0], len(n)
    for n in shared:
        if (module == n or module.startswith(n + ".")) and len(n) > best_len:
            best, best_len = "shared", len(n)
    return best


def allowed_layers(rows: list[tuple[list[str], str]]) -> dict[str, set[str]]:
    """Layer -> the layers it may import (besides itself and the shared modules), from the may-import text:
    named layers (`bo`, `mfgait.sim`), "everything above" (the rows before it) with "except `x`", "everything"."""
    firsts = [names[0] for names, _ in rows]
    short = {n.split(".")[-1]: names[0] for names, _ in rows for n in names}
    short.update({n: names[0] for names, _ in rows for n in names})
    out = {}
    for i, (names, text) in enumerate(rows):
        may: set[str] = set()
        if re.search(r"\beverything\b(?! above)", text):
            may |= set(firsts)
        if "everything above" in text:
            may |= set(firsts[:i])
        except_part = text.split("except", 1)[1] if "except" in text else ""
        for tok in re.findall(r"`([\w.]+)`", text.split("except", 1)[0]):
            if tok in short:
                may.add(short[tok])
        for tok in re.findall(r"`([\w.]+)`", except_part.split(";")[0]):
            may.discard(short.get(tok, tok))
        out[names[0]] = may
    return out


def test_the_checker_finds_circles_and_function_level_imports(tmp_path):
    """The checker itself: a circle closed by an import inside a function, relative imports, `from pkg import
    submodule`."""
    pkg = tmp_path / "mfgait" / "p"
    pkg.mkdir(parents=True)
    (tmp_path / "mfgait" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from mfgait.p import b\n")
    (pkg / "b.py").write_text("def f():\n    from .a import x\n")
    (pkg / "c.py").write_text("import mfgait.p.a\n")
    modules = {"mfgait", "mfgait.p", "mfgait.p.a", "mfgait.p.b", "mfgait.p.c"}
    graph = {m: dict(imports_of(m, tmp_path / (m.replace(".", "/") + ".py"), modules))
             for m in ("mfgait.p.a", "mfgait.p.b", "mfgait.p.c")}
    assert graph["mfgait.p.a"] == {"mfgait.p.b": 1} and graph["mfgait.p.b"] == {"mfgait.p.a": 2}
    assert circles(graph) == [["mfgait.p.a", "mfgait.p.b"]]


def test_the_layer_table_is_read():
    rows, shared = layer_table()
    layers = [names[0] for names, _ in rows]
    assert "mfgait.bo" in layers and "mfgait.cli" in layers and {"mfgait.errors", "mfgait.jsonsafe"} <= shared
    may = allowed_layers(rows)
    assert may["mfgait.bo"] == set()
    assert "mfgait.bo" in may["mfgait.study"]
    for names, _ in rows:
        assert layer_of(names[0] + ".x", rows, shared) == names[0]


def test_no_import_circles():
    found = circles(import_graph())
    assert not found, "import circles (each a set of modules that import each other, directly or round):\n" + \
        "\n".join("  " + " <-> ".join(c) for c in found)


def test_every_module_is_in_a_layer():
    rows, shared = layer_table()
    missing = [m for m in module_files() if layer_of(m, rows, shared) is None]
    assert not missing, f"modules in no layer of docs/ARCHITECTURE.md's table: {missing}"


def upward_imports(graph: dict[str, dict[str, int]], rows: list[tuple[list[str], str]], shared: set[str]
                   ) -> list[tuple[str, int, str]]:
    """The imports against the layer table: (module, line, imported module)."""
    may = allowed_layers(rows)
    bad = []
    for name, targets in sorted(graph.items()):
        src = layer_of(name, rows, shared)
        for target, line in sorted(targets.items()):
            dst = layer_of(target, rows, shared)
            if dst in (src, "shared"):
                continue
            if src == "shared" or dst not in may.get(src, set()):
                bad.append((name, line, target))
    return bad


def test_the_checker_finds_upward_imports():
    rows, shared = layer_table()
    graph = {"mfgait.bo.gp": {"mfgait.study.study": 3, "mfgait.errors": 4, "mfgait.bo.kernels": 5},
             "mfgait.study.study": {"mfgait.bo.gp": 7}, "mfgait.errors": {"mfgait.bo": 1},
             "mfgait.cli": {"mfgait.report.build": 2}}
    assert upward_imports(graph, rows, shared) == [("mfgait.bo.gp", 3, "mfgait.study.study"),
                                                   ("mfgait.errors", 1, "mfgait.bo")]


def test_layers_import_downward_only():
    rows, shared = layer_table()
    files = module_files()
    bad = [f"{files[n].relative_to(ROOT)}:{line}: {n} ({layer_of(n, rows, shared)}) imports {t} "
           f"({layer_of(t, rows, shared)})" for n, line, t in upward_imports(import_graph(), rows, shared)]
    assert not bad, "imports against the layer table of docs/ARCHITECTURE.md:\n" + "\n".join(bad)


@pytest.mark.parametrize("module", ["mfgait.experiment.config", "mfgait.sim.protocol", "mfgait.bo",
                                    "mfgait.bo.choices"])
def test_light_modules_stay_light(module):
    """Reading a config does not load MuJoCo nor all of mfgait.bo (a config is read before every command)."""
    import subprocess
    import sys

    code = f"import sys, {module}; print(sorted(m for m in ('mujoco', 'mfgait.bo.propose') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": str(SRC), "PATH": ""})
    assert out.stdout.strip() == "[]"

