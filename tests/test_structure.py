"""The package's structure: no import cycles between its modules (function-level imports
included; imports under `if TYPE_CHECKING:` are for annotations only and left out)."""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "mjx_mbrl"


def _imports(path: Path) -> set[str]:
    """mjx_mbrl modules that `path` imports."""
    tree = ast.parse(path.read_text())
    skip = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
            for n in ast.walk(node)}
    found = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[1] for a in node.names if a.name.startswith("mjx_mbrl.")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "mjx_mbrl":
            if node.module == "mjx_mbrl":  # from mjx_mbrl import a, b
                found |= {a.name for a in node.names}
            else:
                found.add(node.module.split(".")[1])
    return found - {path.stem}


def graph() -> dict[str, set[str]]:
    mods = {p.stem for p in PKG.glob("*.py") if p.stem != "__init__"}
    return {m: _imports(PKG / f"{m}.py") & mods for m in mods}


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Every import cycle, each as the path that closes it (depth-first search)."""
    found, state = [], {}

    def visit(m, path):
        state[m] = "open"
        for n in sorted(g[m]):
            if state.get(n) == "open":
                found.append(path[path.index(n):] + [n])
            elif n not in state:
                visit(n, path + [n])
        state[m] = "done"
    for m in sorted(g):
        if m not in state:
            visit(m, [m])
    return found


def test_cycle_finder_finds_a_planted_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    g = graph()
    assert {"config", "tasks", "robot", "obs"} <= set(g) and "tasks" in g["config"]
    assert cycles(g) == []
