"""The architecture holds: each package imports only from the layers below it (docs/DESIGN.md,
"Layers"), there are no import cycles, no module imports another's private names, and the
formulations are pure (importing them never imports MuJoCo)."""

from __future__ import annotations

import ast
import subprocess
import sys
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Lowest first. A module may import from its own package and from packages of lower layers only;
# two packages of one layer are independent of each other.
LAYERS: list[tuple[str, list[str]]] = [
    ("lazy exports", ["hmpc._lazy"]),
    ("foundation", ["hmpc.errors", "hmpc.fmt", "hmpc.rotations", "hmpc.timing", "hmpc.stop", "hmpc.native", "codegen"]),
    ("robot", ["hmpc.robot"]),
    ("robot models", ["robots"]),
    ("choreography", ["hmpc.choreography", "choreography"]),
    ("ocp", ["hmpc.ocp"]),
    ("formulations", ["formulations"]),
    ("solvers", ["hmpc.solvers"]),
    ("mpc", ["hmpc.mpc"]),
    ("loop", ["hmpc.loop", "hmpc.deploy"]),
    ("study", ["hmpc.study"]),
    ("command line", ["hmpc.cli"]),
    ("entry points", ["hmpc.__main__", "hmpc"]),
]
SOURCE_PACKAGES = ("hmpc", "formulations", "robots", "choreography", "codegen")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@cache
def modules() -> dict[str, Path]:
    return {module_name(p): p for pkg in SOURCE_PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def owner(module: str) -> tuple[int, str]:
    """(layer rank, package) of a module: the longest package prefix named in LAYERS."""
    best = None
    for rank, (_, packages) in enumerate(LAYERS):
        for pkg in packages:
            if (module == pkg or module.startswith(pkg + ".")) and (best is None or len(pkg) > len(best[1])):
                best = (rank, pkg)
    assert best is not None, f"{module} belongs to no layer: add its package to LAYERS"
    return best


def imports(module: str) -> list[tuple[str, list[str], int]]:
    """(imported module, names taken from it, line) for every import of the project's own modules,
    at module level and inside functions alike."""
    tree = ast.parse(modules()[module].read_text())
    package = module if modules()[module].name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names if a.name.split(".")[0] in SOURCE_PACKAGES]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            if base.split(".")[0] not in SOURCE_PACKAGES:
                continue
            names = [a.name for a in node.names]
            submodules = [n for n in names if f"{base}.{n}" in modules()]
            out += [(f"{base}.{n}", [], node.lineno) for n in submodules]
            rest = [n for n in names if n not in submodules]
            if rest:
                out.append((base, rest, node.lineno))
    return out


def test_every_module_belongs_to_a_layer():
    for module in modules():
        owner(module)


def test_layers_import_only_downwards():
    wrong = []
    for module in modules():
        rank, pkg = owner(module)
        for target, _, line in imports(module):
            t_rank, t_pkg = owner(target)
            if t_rank > rank or (t_rank == rank and t_pkg != pkg):
                wrong.append(f"{modules()[module].relative_to(ROOT)}:{line} ({LAYERS[rank][0]}) imports {target}"
                             f" ({LAYERS[t_rank][0]})")
    assert not wrong, "imports against the layering:\n" + "\n".join(wrong)


def test_no_import_cycles():
    graph = {m: {t for t, _, _ in imports(m) if t in modules()} for m in modules()}
    state: dict[str, int] = {}  # 1 on the stack, 2 done

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for t in sorted(graph[m]):
            if state.get(t) == 1:
                cycle = path[path.index(t):] + [t] if t in path else [m, t]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if t not in state:
                visit(t, path + [t])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])


def test_no_module_imports_private_names_of_another():
    wrong = [f"{modules()[m].relative_to(ROOT)}:{line} takes {n} from {target}"
             for m in modules() for target, names, line in imports(m)
             for n in names if n.startswith("_") and not n.startswith("__") and target != m]
    assert not wrong, "\n".join(wrong)


def test_formulations_never_import_mujoco():
    """In a fresh interpreter: every module of formulations/ imported, and MuJoCo is not."""
    names = sorted(m for m in modules() if m.split(".")[0] == "formulations")
    assert len(names) >= 3
    code = "import sys\n" + "".join(f"import {n}\n" for n in names) + \
        "bad = [m for m in sys.modules if m == 'mujoco' or m.startswith('mujoco.')]\nprint(bad)\n" \
        "sys.exit(1 if bad else 0)\n"
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, f"importing {names} imported MuJoCo: {run.stdout}{run.stderr}"


def test_the_checker_sees_a_wrong_import(tmp_path, monkeypatch):
    """The check itself: a formulation that imports the loop is seen, and seen as upwards."""
    probe = tmp_path / "probe.py"
    probe.write_text("import numpy\n\ndef f():\n    from hmpc.loop import sim\n    from hmpc.ocp import _private\n")
    monkeypatch.setitem(modules(), "formulations._probe", probe)
    found = {t: names for t, names, _ in imports("formulations._probe")}
    assert set(found) == {"hmpc.loop.sim", "hmpc.ocp"} and found["hmpc.ocp"] == ["_private"]
    assert owner("hmpc.loop.sim")[0] > owner("formulations._probe")[0]


def private_uses(path: Path) -> list[tuple[int, str, str]]:
    """(line, object, attribute) of every `obj._name` in a module where obj is not self or cls and
    `_name` is not defined in that module (a class may use its own private members on another
    instance of itself, as `for_thread` does)."""
    tree = ast.parse(path.read_text())
    own = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute) and isinstance(n.ctx, ast.Store)}
    own |= {n.name for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))}
    own |= {t.id for n in ast.walk(tree) if isinstance(n, (ast.Assign, ast.AnnAssign))
            for t in (n.targets if isinstance(n, ast.Assign) else [n.target]) if isinstance(t, ast.Name)}
    out = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Attribute) and n.attr.startswith("_") and not n.attr.startswith("__"):
            obj = n.value.id if isinstance(n.value, ast.Name) else ast.unparse(n.value)
            if obj not in ("self", "cls") and n.attr not in own:
                out.append((n.lineno, obj, n.attr))
    return out


def test_no_module_uses_private_members_of_another():
    wrong = [f"{p.relative_to(ROOT)}:{line} uses {obj}.{attr}" for m, p in modules().items()
             for line, obj, attr in private_uses(p)]
    assert not wrong, "private members used from outside their module:\n" + "\n".join(wrong)


def test_private_use_check_sees_one(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("class A:\n    def f(self, other):\n        self._x = other._x\n        return ctrl._solve(1)\n")
    assert private_uses(probe) == [(4, "ctrl", "_solve")]


def test_no_lazy_export_is_named_like_a_submodule():
    """Importing a submodule sets it as an attribute of its package, which would replace an exported
    object of the same name (say, a function `dance` of the module `dance`)."""
    import importlib

    clashes = []
    for name, path in modules().items():
        if path.name != "__init__.py" or not name.startswith("hmpc"):
            continue
        package = importlib.import_module(name)
        submodules = {p.stem for p in path.parent.glob("*.py")} | {p.name for p in path.parent.iterdir() if
                                                                   (p / "__init__.py").is_file()}
        clashes += [f"{name}.{n}" for n in getattr(package, "__all__", []) if n in submodules]
    assert not clashes, f"exported names that are also submodules: {clashes}"
