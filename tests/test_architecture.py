"""The layers of hhi_ml point one way: a module imports only from its own layer or the layers below.

Every module under src/hhi_ml is parsed (never imported) and every ``hhi_ml`` import is found — at
module level, inside functions (lazy imports count: they run), under ``TYPE_CHECKING``, and a
registry's ``"hhi_ml.<module>:<attribute>"`` string (imported by name when asked for). The order is
:data:`LAYERS`, lowest first; docs/architecture.md quotes it (checked below). Modules of one layer
may import each other, but never in a circle — nor may any two modules anywhere.
"""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "hhi_ml"
DOC = ROOT / "docs" / "architecture.md"

#: (layer, its top-level modules and subpackages of hhi_ml), lowest first. ``hhi_ml`` is the package's
#: own ``__init__`` (its version).
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("foundations", ("hhi_ml", "errors", "io_utils", "locks", "config", "metrics", "signals", "tables", "plots")),
    ("dataset", ("dataset", "describe")),
    ("robot", ("robot",)),
    ("recordings", ("importers", "sim")),
    ("models", ("models",)),
    ("tracking", ("tracking",)),
    ("training", ("training",)),
    ("batched", ("batched",)),
    ("decoders at work", ("orchestration", "tuning", "retrain", "playback", "live", "looptrain")),
    ("study", ("study",)),
    ("commands", ("commands",)),
    ("cli", ("cli",)),
    ("bench", ("bench",)),
)
LAYER_OF = {unit: i for i, (_, units) in enumerate(LAYERS) for unit in units}
REGISTRY_ENTRY = re.compile(r"^(hhi_ml(?:\.\w+)+):\w+$")


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def unit_of(module: str) -> str:
    """``hhi_ml.importers.motive`` → ``importers``; ``hhi_ml`` → ``hhi_ml``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


@functools.lru_cache(maxsize=1)
def modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py")) if "__pycache__" not in p.parts}


def _resolve(name: str) -> str:
    """The module an imported name lives in: the longest prefix that is a module of the package."""
    known = modules()
    while name not in known and "." in name:
        name = name.rpartition(".")[0]
    return name


def _imported(node: ast.AST, module: str, is_package: bool) -> list[str]:
    """The dotted names one AST node imports (``from a import b`` → ``a.b``, resolved later)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if isinstance(node, ast.ImportFrom):
        base = node.module or ""
        if node.level:
            package = module.split(".") if is_package else module.split(".")[:-1]
            package = package[:len(package) - (node.level - 1)]
            base = ".".join(package + ([node.module] if node.module else []))
        return [f"{base}.{a.name}" for a in node.names]
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        match = REGISTRY_ENTRY.match(node.value)
        return [match.group(1)] if match else []
    return []


@functools.lru_cache(maxsize=1)
def trees() -> dict[str, ast.Module]:
    """Every module's syntax tree, parsed once (never imported)."""
    return {module: ast.parse(path.read_text(encoding="utf-8"), str(path)) for module, path in modules().items()}


@functools.lru_cache(maxsize=1)
def imports() -> tuple[tuple[str, int, str], ...]:
    """(importing module, line, imported module) for every import of hhi_ml inside hhi_ml."""
    out = []
    for module, path in modules().items():
        is_package = path.name == "__init__.py"
        for node in ast.walk(trees()[module]):
            for name in _imported(node, module, is_package):
                if name == "hhi_ml" or name.startswith("hhi_ml."):
                    target = _resolve(name)
                    if target != module:
                        out.append((module, node.lineno, target))
    return tuple(out)


def _where(module: str, line: int | None = None) -> str:
    path = modules()[module].relative_to(ROOT).as_posix()
    return path if line is None else f"{path}:{line}"


def _layer(unit: str) -> str:
    return f"{LAYER_OF[unit]} {LAYERS[LAYER_OF[unit]][0]}"


def _circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one node (Tarjan), each sorted."""
    index, low, stack, on_stack, groups = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return groups


def render_layers() -> str:
    """The table docs/architecture.md quotes between its ``layers`` markers."""
    rows = ["| layer | name | modules (`hhi_ml.…`) |", "|---|---|---|"]
    rows += [f"| {i} | {name} | {', '.join(f'`{u}`' for u in units)} |" for i, (name, units) in enumerate(LAYERS)]
    return "\n".join(rows)


def test_every_module_has_a_layer_and_every_layer_name_is_a_module():
    units = {unit_of(m) for m in modules()}
    unplaced = sorted(units - set(LAYER_OF))
    assert not unplaced, f"{', '.join(unplaced)}: not in any layer of tests/test_architecture.py LAYERS (place it)"
    stale = sorted(set(LAYER_OF) - units)
    assert not stale, f"LAYERS names {', '.join(stale)}, which src/hhi_ml does not hold (remove it)"


def test_no_import_points_up_a_layer():
    upward = [f"{_where(m, line)} imports {t} (layer {_layer(unit_of(t))}) from layer {_layer(unit_of(m))}"
              for m, line, t in imports()
              if unit_of(m) in LAYER_OF and unit_of(t) in LAYER_OF and LAYER_OF[unit_of(t)] > LAYER_OF[unit_of(m)]]
    assert not upward, "imports pointing up a layer:\n" + "\n".join(upward)


def _one_circle(edges: dict[str, set[str]], group: list[str]) -> list[str]:
    """A shortest circle through ``group[0]`` inside ``group`` (breadth first), start repeated at the end."""
    start, inside = group[0], set(group)
    came_from: dict[str, str] = {}
    frontier = [start]
    while frontier:
        step = []
        for v in frontier:
            for w in sorted(edges.get(v, set()) & inside):
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(came_from[path[-1]])
                    return path[::-1] + [start]
                if w not in came_from:
                    came_from[w] = v
                    step.append(w)
        frontier = step
    return group


def _circle_report(edges: dict[str, set[str]], of) -> list[str]:
    """Each circle as ``a → b → a: <file:line> imports …; …`` (``of`` maps a module to its node)."""
    found = []
    for group in _circles(edges):
        circle = _one_circle(edges, group)
        links = [next(f"{_where(m, line)} imports {t}" for m, line, t in imports() if of(m) == a and of(t) == b)
                 for a, b in zip(circle, circle[1:])]
        found.append(f"{' → '.join(circle)}: " + "; ".join(links))
    return found


def test_no_two_modules_import_each_other_in_a_circle():
    edges: dict[str, set[str]] = {}
    for m, _, t in imports():
        edges.setdefault(m, set()).add(t)
    found = _circle_report(edges, lambda m: m)
    assert not found, "modules importing each other in a circle:\n" + "\n".join(found)


def test_peers_of_a_layer_never_import_each_other_in_a_circle():
    edges: dict[str, set[str]] = {}
    for m, _, t in imports():
        if unit_of(m) != unit_of(t):
            edges.setdefault(unit_of(m), set()).add(unit_of(t))
    found = _circle_report(edges, unit_of)
    assert not found, "parts of hhi_ml importing each other in a circle:\n" + "\n".join(found)


def test_the_architecture_page_quotes_the_layers():
    text = DOC.read_text(encoding="utf-8")
    quoted = re.search(r"<!-- layers -->\n(.*?)\n<!-- /layers -->", text, re.DOTALL)
    assert quoted, f"{DOC.relative_to(ROOT)}: no <!-- layers --> … <!-- /layers --> block"
    assert quoted.group(1).strip() == render_layers(), (
        f"{DOC.relative_to(ROOT)}: the layer table differs from tests/test_architecture.py LAYERS; "
        f"paste:\n{render_layers()}")


def test_the_scan_sees_lazy_relative_and_registry_imports():
    """The parser itself: a lazy import inside a function, a relative import and a registry string all count."""
    source = ("from . import base\n"
              "def f():\n    from hhi_ml.commands import study\n"
              "READERS = {'x': 'hhi_ml.importers.thesis:READER'}\n")
    found = [name for node in ast.walk(ast.parse(source)) for name in _imported(node, "hhi_ml.importers.x", False)]
    assert sorted(found) == ["hhi_ml.commands.study", "hhi_ml.importers.base", "hhi_ml.importers.thesis"]


def test_every_registry_string_names_the_module_that_defines_it():
    """``"hhi_ml.<module>:<attribute>"`` names where the attribute is assigned or defined, never a module
    re-exporting it (a re-exporting shim is how importers/motive.py and motive_daq.py imported each other)."""
    wrong = []
    for module in modules():
        for node in ast.walk(trees()[module]):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and REGISTRY_ENTRY.match(node.value):
                target, attribute = node.value.split(":")
                if target not in modules() or attribute not in _defined_at_top(trees()[target]):
                    wrong.append(f"{_where(module, node.lineno)}: {node.value!r} — {target} does not define {attribute}")
    assert not wrong, "\n".join(wrong)


def _defined_at_top(tree: ast.Module) -> set[str]:
    names = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            for target in node.targets if isinstance(node, ast.Assign) else [node.target]:
                names |= {n.id for n in ast.walk(target) if isinstance(n, ast.Name)}
    return names


# Lightning costs seconds to import: only what fits a network by gradient descent may load it at import
# time (the network's own fitting, and sweeps, which prune through a Lightning callback). Everything else —
# a closed-form decoder's training, predict, eval, serve, playback, the study's analyses — imports it only
# inside the function that fits a network.
LIGHTNING = ("lightning", "pytorch_lightning", "hhi_ml.models.lightning", "hhi_ml.tuning.pruning")
MAY_IMPORT_LIGHTNING = ("hhi_ml.models.lightning", "hhi_ml.tuning")


def test_only_network_fitting_imports_lightning_at_import_time():
    import ast
    from pathlib import Path

    import hhi_ml

    root = Path(hhi_ml.__file__).resolve().parent
    found = []
    for path in sorted(root.rglob("*.py")):
        module = "hhi_ml." + ".".join(path.relative_to(root).with_suffix("").parts)
        if module.startswith(MAY_IMPORT_LIGHTNING):
            continue
        for node in ast.parse(path.read_text()).body:  # module level only: a lazy import inside a def is fine
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module] if isinstance(node, ast.ImportFrom) and node.module else []
            found += [f"{path.relative_to(root)}:{node.lineno} imports {n}" for n in names if n.startswith(LIGHTNING)]
    assert not found, "\n".join(found)
