"""The package's structure: subpackages in layer order, every import pointing down (or within its
own subpackage), and no import cycles between modules. Function-level imports count; imports under
`if TYPE_CHECKING:` are for annotations only and are left out. Project imports sit at the top of
their module (the CLI's verbs and the modules that need an optional dependency aside), so the
graph can be read from the heads of the files. And the scripts no test runs (benchmarks/) use only
names the package still has."""

import ast
import types
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "mjx_mbrl"
# lowest first: a module may import from its own layer and those before it
LAYERS = ("core", "sim", "model", "plan", "io", "learn", "run", "robots", "baselines", "experiments", "cli")
# project modules that import an optional dependency (brax) at their top: imported where they are used
OPTIONAL = {"mjx_mbrl.baselines.brax_env"}


def _imports(tree: ast.AST) -> set[str]:
    """Dotted mjx_mbrl modules (or names imported from a package) that `tree` imports."""
    skip = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
            for n in ast.walk(node)}
    found = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "mjx_mbrl"}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "mjx_mbrl":
            # `from mjx_mbrl.sim import robot` names the module mjx_mbrl.sim.robot
            found |= {f"{node.module}.{a.name}" for a in node.names}
    return found


def modules() -> dict[str, Path]:
    """'layer.module' -> path for every module of the package (subpackage __init__ as 'layer')."""
    out = {}
    for p in PKG.rglob("*.py"):
        rel = p.relative_to(PKG).with_suffix("").parts
        if rel[-1] in ("__init__", "__main__"):
            rel = rel[:-1]
        if rel:
            out[".".join(rel)] = p
    return out


def graph() -> dict[str, set[str]]:
    """Module -> the package's modules it imports (names relative to mjx_mbrl)."""
    mods = modules()
    g = {}
    for m, p in mods.items():
        deps = set()
        for name in _imports(ast.parse(p.read_text())):
            parts = name.split(".")[1:]
            while parts and ".".join(parts) not in mods:  # `from x.y import func`: the module is x.y
                parts = parts[:-1]
            if parts:
                deps.add(".".join(parts))
        g[m] = deps - {m}
    return g


def upward(g: dict[str, set[str]], layers=LAYERS) -> list[str]:
    """'a -> b' for every import of a module from a higher layer than its own (or from no layer)."""
    rank = {name: i for i, name in enumerate(layers)}
    bad = []
    for m, deps in sorted(g.items()):
        for d in sorted(deps):
            top_m, top_d = m.split(".")[0], d.split(".")[0]
            if top_m not in rank or top_d not in rank or rank[top_d] > rank[top_m]:
                bad.append(f"{m} -> {d}")
    return bad


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Every import cycle, each as the path that closes it (depth-first search)."""
    found, state = [], {}

    def walk(m, path):
        state[m] = "open"
        for n in sorted(g.get(m, ())):
            if state.get(n) == "open":
                found.append(path[path.index(n):] + [n])
            elif n not in state:
                walk(n, path + [n])
        state[m] = "done"
    for m in sorted(g):
        if m not in state:
            walk(m, [m])
    return found


def function_imports(tree: ast.AST) -> list[str]:
    """'line: module' for every mjx_mbrl import inside a function, OPTIONAL modules aside."""
    found = []
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for node in ast.walk(fn):
                names = ([node.module] if isinstance(node, ast.ImportFrom) and node.module else
                         [a.name for a in node.names] if isinstance(node, ast.Import) else [])
                found += [f"{node.lineno}: {n}" for n in names if n.split(".")[0] == "mjx_mbrl" and n not in OPTIONAL]
    return found


def test_cycle_finder_finds_a_planted_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_layer_check_finds_a_planted_upward_import():
    # a function-level import of the planner from the simulator, and a module outside every layer
    tree = ast.parse("def f():\n    from mjx_mbrl.plan import cem\n")
    assert _imports(tree) == {"mjx_mbrl.plan.cem"}
    g = {"sim.robot": {"plan.cem", "core.obs"}, "plan.cem": {"core.rollout"}, "core.obs": set(),
         "core.rollout": set(), "stray": {"core.obs"}}
    assert upward(g) == ["sim.robot -> plan.cem", "stray -> core.obs"]


def test_every_module_is_in_a_layer_and_imports_point_down():
    g = graph()
    assert {"core.config", "core.obs", "sim.robot", "plan.mpc", "run.host", "robots.realtime", "cli.main"} <= set(g)
    assert "core.config" in g["sim.robot"]  # the graph sees real imports
    assert upward(g) == []


def test_io_needs_no_learning_code():
    g = graph()
    assert {"io.results", "io.checkpoint", "core.metrics"} <= set(g)
    assert {m: sorted(d for d in deps if d.split(".")[0] not in ("core", "sim", "io"))
            for m, deps in g.items() if m.split(".")[0] == "io"} == {m: [] for m in g if m.split(".")[0] == "io"}


def test_external_robots_sit_above_the_host_loop():
    g = graph()
    assert {"robots.hostenv", "robots.realtime", "robots.external"} <= set(g)
    assert "run.host" in g["robots.external"]  # the graph sees the robots' job on the host loop
    assert [e for e in upward(g) if "robots" in e] == []


def test_function_import_check_finds_a_planted_one():
    tree = ast.parse("import mjx_mbrl.core.obs\n\ndef f():\n    import numpy\n    from mjx_mbrl.plan import cem\n\n"
                     "def g():\n    from mjx_mbrl.baselines.brax_env import MinitaurEnv\n")
    assert function_imports(tree) == ["5: mjx_mbrl.plan"]


def test_project_imports_sit_at_the_top_outside_the_cli():
    found = {m: function_imports(ast.parse(p.read_text())) for m, p in modules().items() if m.split(".")[0] != "cli"}
    assert {m: lines for m, lines in found.items() if lines} == {}


def test_no_import_cycles():
    assert cycles(graph()) == []


SCRIPTS = [p for d in ("benchmarks",) for p in sorted((PKG.parent / d).glob("*.py"))]


def missing_names(source: str) -> list[str]:
    """Package names a script uses that the package does not define: `from mjx_mbrl.x import y`
    where x has no y, and `alias.attr` where alias is an imported mjx_mbrl module without attr
    (what a rename inside the package leaves behind in scripts no test runs)."""
    import importlib

    def resolve(dotted):
        try:
            return importlib.import_module(dotted)
        except ImportError:
            parent, _, name = dotted.rpartition(".")
            return getattr(importlib.import_module(parent), name, None)

    aliases, missing = {}, []
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "mjx_mbrl":
            for a in node.names:
                obj = resolve(f"{node.module}.{a.name}")
                if obj is None:
                    missing.append(f"{node.module}.{a.name}")
                elif isinstance(obj, types.ModuleType):
                    aliases[a.asname or a.name] = obj
        elif isinstance(node, ast.Import):
            aliases.update({a.asname: resolve(a.name) for a in node.names
                            if a.asname and a.name.split(".")[0] == "mjx_mbrl"})
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
            if not hasattr(aliases[node.value.id], node.attr):
                missing.append(f"{aliases[node.value.id].__name__}.{node.attr}")
    return missing


def test_name_check_finds_a_planted_stale_name():
    src = "from mjx_mbrl.core import obs as O\nfrom mjx_mbrl.model import fused\nx = fused._wrap(O.YAW)\n"
    assert missing_names(src) == ["mjx_mbrl.model.fused._wrap"]
    assert missing_names("from mjx_mbrl.core.obs import wrap, nowhere\n") == ["mjx_mbrl.core.obs.nowhere"]


def test_benchmark_and_experiment_scripts_use_only_names_the_package_has():
    assert len(SCRIPTS) >= 5 and any(p.name == "kernels.py" for p in SCRIPTS)
    found = {p.name: missing_names(p.read_text()) for p in SCRIPTS}
    assert {name: names for name, names in found.items() if names} == {}


# the Pallas kernels and their wrappers take many arrays by design
KERNELS = {"model/fused.py", "model/fused_loss.py"}
MOST_PARAMETERS, MOST_LINES, MANY_PARAMETER_FUNCTIONS = 6, 60, 5


def function_sizes(tree: ast.AST) -> list[tuple[str, int, int]]:
    """(name, parameters (self / cls not counted), lines) of every function in `tree`."""
    out = []
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = fn.args
            n = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + bool(a.vararg) + bool(a.kwarg)
            n -= bool(a.args) and a.args[0].arg in ("self", "cls")
            out.append((fn.name, n, fn.end_lineno - fn.lineno + 1))
    return out


def test_size_check_counts_a_planted_function():
    src = "class A:\n    def f(self, a, b, *c, d=1, **e):\n        pass\n" + "\n".join(["def g():"] + ["    x = 1"] * 61)
    assert sorted(function_sizes(ast.parse(src))) == [("f", 5, 2), ("g", 0, 62)]


def test_functions_are_short_and_take_few_parameters():
    """Outside the kernels: no function over 60 lines, and at most 5 that take more than 6
    parameters (the rest group theirs into the typed configs or a small dataclass)."""
    sizes = [(f"{p.relative_to(PKG)}:{name}", n, lines) for p in sorted(PKG.rglob("*.py"))
             if str(p.relative_to(PKG)) not in KERNELS for name, n, lines in function_sizes(ast.parse(p.read_text()))]
    assert [(k, lines) for k, _, lines in sizes if lines > MOST_LINES] == []
    many = [k for k, n, _ in sizes if n > MOST_PARAMETERS]
    assert len(many) <= MANY_PARAMETER_FUNCTIONS, many
