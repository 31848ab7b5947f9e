"""The package layout holds: each layer imports only the layers below it, no module imports
itself back through others, pano_dataset never imports pano_policy, and the CLI starts
without torch, lerobot or the simulator."""

import ast
import subprocess
import sys
from pathlib import Path

import pano_dataset

PACKAGE = Path(pano_dataset.__file__).parent
# lowest first; a module may import its own layer and those before it
LAYERS = [("errors", "paths", "hashing", "sizes"), ("scenes",), ("sim",), ("expert",),
          ("format",), ("build",), ("read",), ("cli",)]
RANK = {name: k for k, names in enumerate(LAYERS) for name in names}


def _module(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> list[tuple[str, bool]]:
    """(module imported, at module level?) for every pano import in a file, outside
    ``TYPE_CHECKING`` blocks (annotations only)."""
    mod, tree = _module(path), ast.parse(path.read_text())
    package = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    found = []

    def visit(node, top):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            return
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.append((target, top))
        elif isinstance(node, ast.Import):
            found.extend((a.name, top) for a in node.names)
        inner = top and not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
        for child in ast.iter_child_nodes(node):
            visit(child, inner)

    for node in tree.body:
        visit(node, True)
    return [(t, top) for t, top in found if t.split(".")[0] in ("pano_dataset", "pano_policy")]


def _layer(module: str) -> int:
    parts = module.split(".")
    return RANK.get(parts[1], 0) if len(parts) > 1 else 0


def test_each_layer_imports_only_the_layers_below_it():
    upward = []
    for path in sorted(PACKAGE.rglob("*.py")):
        mod = _module(path)
        for target, _ in _imports(path):
            assert not target.startswith("pano_policy"), f"{mod} imports {target}"
            if _layer(target) > _layer(mod):
                upward.append(f"{mod} -> {target}")
    assert upward == []


def test_module_level_imports_have_no_cycles():
    graph = {}
    modules = {_module(p): p for p in PACKAGE.rglob("*.py")}
    for mod, path in modules.items():
        graph[mod] = {t for t, top in _imports(path) if top and t in modules and t != mod}
    state: dict[str, int] = {}

    def visit(node, trail):
        if state.get(node) == 1:
            raise AssertionError("import cycle: " + " -> ".join(trail + [node]))
        if state.get(node) == 2:
            return
        state[node] = 1
        for nxt in sorted(graph[node]):
            # a package's __init__ importing its own submodules is how packages work
            if not nxt.startswith(node + "."):
                visit(nxt, trail + [node])
        state[node] = 2

    for mod in sorted(graph):
        visit(mod, [])


def test_the_cli_starts_without_torch_lerobot_or_the_simulator():
    code = ("import sys; from pano_dataset.cli import build_parser; build_parser(); "
            "print(sorted(m for m in ('torch', 'lerobot', 'pybullet', 'scipy', 'matplotlib', "
            "'pano_dataset.sim.simulator') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"
