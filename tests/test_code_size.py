"""Size limits of src/mfgait: no function over 80 lines and no module over 600 lines without a reason.

A long function or module is allowed when its docstring says why it is kept in one piece (a sentence starting
with "Kept in one piece"): a hot loop whose state lives in locals, a module that is one idea. Anything else
over the limit is split.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"


MAX_FUNCTION_LINES = 80
REASON = "Kept in one piece"


def long_functions(root: Path = SRC / "mfgait") -> list[tuple[Path, int, str, int]]:
    """Functions of more than MAX_FUNCTION_LINES lines (decorators excluded) whose docstring gives no reason
    (a sentence starting with REASON): (file, line, name, length)."""
    out = []
    for f in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(f.read_text(), filename=str(f))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES and REASON not in (ast.get_docstring(node) or ""):
                    out.append((f, node.lineno, node.name, n))
    return out


def test_long_functions_are_found(tmp_path):
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    (tmp_path / "a.py").write_text(f"def long():\n{body}\n\n\ndef short():\n    return 1\n\n\n"
                                   f"def explained():\n    '''{REASON}: a reason.'''\n{body}\n")
    assert [(name, n) for _, _, name, n in long_functions(tmp_path)] == [("long", MAX_FUNCTION_LINES + 1)]


def test_no_function_over_80_lines_without_a_reason():
    found = long_functions()
    assert not found, (f"functions over {MAX_FUNCTION_LINES} lines with no '{REASON}: ...' reason in their "
                       "docstring:\n" + "\n".join(f"  {f.relative_to(ROOT)}:{line} {name} ({n} lines)"
                                                  for f, line, name, n in found))


MAX_MODULE_LINES = 600


def test_no_module_over_600_lines_without_a_reason():
    found = []
    for f in sorted((SRC / "mfgait").rglob("*.py")):
        text = f.read_text()
        n = text.count("\n")
        if n > MAX_MODULE_LINES and REASON not in (ast.get_docstring(
                ast.parse(text)) or ""):
            found.append(f"  {f.relative_to(ROOT)} ({n} lines)")
    assert not found, f"modules over {MAX_MODULE_LINES} lines with no '{REASON}: ...' reason:\n" + "\n".join(found)
