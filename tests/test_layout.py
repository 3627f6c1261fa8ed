"""The house: imports run one way, between packages that each state their rule.

Every import of swingctl/, stages/ and backends/ is read with ast, the ones inside functions
and under TYPE_CHECKING included (a deferred import is still an arrow: it hides a circle,
it does not remove it). docs/architecture.md draws the layout these tests hold.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ROOTS = ("swingctl", "stages", "backends")

# swingctl's packages, lowest first: a package imports only those before it (and itself).
LAYERS = [
    "swingctl.common",
    "swingctl.record",
    "swingctl.data",
    "swingctl.config",
    "swingctl.export",
    "swingctl.hw",
    "swingctl.learn",
    "swingctl.rig",
    "swingctl.view",
    "swingctl.sweep",
    "swingctl.sysid",
    "swingctl.deploy",
    "swingctl.reproduce",
    "swingctl.commands",
    "swingctl.cli",
    "swingctl.__main__",
]
# the command modules that are not commands: what several commands share
COMMAND_HELPERS = {"options", "recorder", "render"}
MAX_TOP_LEVEL = 4  # files directly in swingctl/ besides __init__.py and __main__.py


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@cache
def modules() -> dict[str, Path]:
    return {_module_name(p): p for r in ROOTS for p in sorted((ROOT / r).rglob("*.py"))}


def _owner(name: str) -> str | None:
    """The module of ours that `name` (a module or a name in one) is, or None."""
    known = modules()
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


@cache
def imports() -> dict[str, frozenset[str]]:
    """Each module's imports of our modules, every import statement in the file counted."""
    out: dict[str, frozenset[str]] = {}
    for name, path in modules().items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*up, base] if base else up)
                targets = [base] + [f"{base}.{a.name}" for a in node.names if a.name != "*"]
            else:
                continue
            found |= {o for t in targets if (o := _owner(t)) is not None}
        found.discard(name)
        if name.count("."):  # `import swingctl` for __version__: the root's __init__ only
            found.discard(name.split(".")[0])
        out[name] = frozenset(found)
    return out


def _layer(module: str) -> str | None:
    return next((p for p in LAYERS if module == p or module.startswith(p + ".")), None)


def test_no_import_cycle() -> None:
    graph = imports()
    state: dict[str, int] = {}  # 1 on the path being walked, 2 done
    stack: list[str] = []
    cycles: list[list[str]] = []

    def walk(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycles.append([*stack[stack.index(n) :], n])
            elif n not in state:
                walk(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            walk(m)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_the_backends_never_import_each_other() -> None:
    bad = [
        f"{m} -> {n}"
        for m, ns in imports().items()
        for n in ns
        for a, b in (("backends.sim", "backends.hardware"), ("backends.hardware", "backends.sim"))
        if (m == a or m.startswith(a + ".")) and (n == b or n.startswith(b + "."))
    ]
    assert not bad, bad


def test_imports_run_down_between_the_roots() -> None:
    """backends imports neither stages nor swingctl; stages does not import swingctl."""
    rank = {"backends": 0, "stages": 1, "swingctl": 2}
    bad = [
        f"{m} -> {n}"
        for m, ns in imports().items()
        for n in ns
        if rank[n.split(".")[0]] > rank[m.split(".")[0]]
    ]
    assert not bad, bad


def test_imports_run_down_between_swingctl_packages() -> None:
    unplaced = [m for m in modules() if m.startswith("swingctl.") and _layer(m) is None]
    assert not unplaced, f"modules in no layer of LAYERS: {unplaced}"
    bad = []
    for m, ns in imports().items():
        if not m.startswith("swingctl."):
            continue
        here = LAYERS.index(_layer(m))  # type: ignore[arg-type]
        for n in ns:
            if n.startswith("swingctl.") and LAYERS.index(_layer(n)) > here:  # type: ignore[arg-type]
                bad.append(f"{m} -> {n}")
    assert not bad, "upward imports:\n" + "\n".join(sorted(bad))


def test_commands_never_call_each_other() -> None:
    bad = [
        f"{m} -> {n}"
        for m, ns in imports().items()
        if m.startswith("swingctl.commands.")
        for n in ns
        if n.startswith("swingctl.commands.") and n.split(".")[-1] not in COMMAND_HELPERS
    ]
    assert not bad, bad


def test_swingctl_holds_at_most_four_files_beside_its_packages() -> None:
    top = sorted(
        p.name
        for p in (ROOT / "swingctl").glob("*.py")
        if p.name not in ("__init__.py", "__main__.py")
    )
    assert len(top) <= MAX_TOP_LEVEL, top


def test_every_package_states_its_rule() -> None:
    for r in ROOTS:
        for d in [ROOT / r, *(p for p in (ROOT / r).rglob("*") if p.is_dir())]:
            if d.name == "__pycache__" or not any(d.glob("*.py")):
                continue
            init = d / "__init__.py"
            assert init.is_file(), f"{d.relative_to(ROOT)} has no __init__.py"
            doc = ast.get_docstring(ast.parse(init.read_text()))
            assert doc, f"{init.relative_to(ROOT)} states no rule (no docstring)"


def _third_party(path: Path) -> set[str]:
    """The top-level names of every package `path` imports, wherever in the file."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            found.add(node.module.split(".")[0])
    return found


def test_optuna_is_imported_in_sweep_and_sysid_only() -> None:
    bad = [
        m
        for m, p in modules().items()
        if "optuna" in _third_party(p) and not m.startswith(("swingctl.sweep.", "swingctl.sysid."))
    ]
    assert not bad, bad


def _loaded_after(code: str, cwd: Path = ROOT) -> set[str]:
    """The top-level packages loaded once `code` has run (and exited) in a fresh interpreter."""
    report = "import atexit, sys; atexit.register(lambda: print('LOADED', *sys.modules))"
    out = subprocess.run(
        [sys.executable, "-c", f"{report}\n{code}"], capture_output=True, text=True, cwd=cwd
    )
    assert out.returncode == 0, out.stderr
    line = next(x for x in out.stdout.splitlines()[::-1] if x.startswith("LOADED "))
    return {m.split(".")[0] for m in line.split()[1:]}


HEAVY = {"optuna", "mujoco", "torch"}


def test_reading_a_recipe_loads_no_optuna_mujoco_or_torch() -> None:
    """Every collect worker and `swingctl objects` reads a recipe: it must not cost a sweep's,
    a simulator's or a network's import."""
    loaded = _loaded_after(
        "from swingctl.config.recipe import load\n"
        "load('recipes/hardware.toml'); load('recipes/smoke.toml')"
    )
    assert "swingctl" in loaded and not loaded & HEAVY, loaded & HEAVY


HARDWARE_RECIPE = str(ROOT / "recipes" / "hardware.toml")


@pytest.mark.parametrize(
    "args",
    [
        ["collect", HARDWARE_RECIPE, "--backend", "hardware", "--out", "ds"],
        ["stage", "tilt", "--recipe", HARDWARE_RECIPE, "--backend", "hardware"],
    ],
    ids=["collect", "stage"],
)
def test_a_hardware_dry_run_loads_no_mujoco(tmp_path: Path, args: list[str]) -> None:
    """`--backend hardware --dry-run`: the factory imports the sim backend only for the sim."""
    argv = ["swingctl", *args, "--dry-run", "--json"]
    loaded = _loaded_after(
        f"import sys\nfrom swingctl.cli import main\nsys.argv = {argv!r}\n"
        "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code",
        cwd=tmp_path,
    )
    assert "backends" in loaded and "mujoco" not in loaded
