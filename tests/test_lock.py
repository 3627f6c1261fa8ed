"""The lock: constraints.txt pins what is installed, pyproject admits it, setup.sh uses it."""

from __future__ import annotations

import tomllib
from importlib import metadata

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

from tests.conftest import ROOT


def _pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"constraints.txt: {line!r} is not name==version"
            pins[canonicalize_name(name)] = version
    return pins


def test_constraints_pin_the_measured_stack_and_pyproject_admits_it() -> None:
    pins = _pins()
    assert "swingctl" not in pins
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    for dep in project["dependencies"]:
        req = Requirement(dep)
        pinned = pins.get(canonicalize_name(req.name))
        assert pinned is not None, f"{req.name} is not pinned in constraints.txt"
        assert req.specifier.contains(Version(pinned), prereleases=True), (dep, pinned)
    for name in ("mujoco", "torch", "numpy", "rerun-sdk", "optuna"):
        assert canonicalize_name(name) in pins


def test_the_environment_is_the_locked_one() -> None:
    """A drifted .venv (a package upgraded by hand) fails here: rerun scripts/setup.sh, or
    scripts/lock.sh after a deliberate upgrade."""
    pins = _pins()
    for name in ("mujoco", "torch", "numpy", "rerun-sdk", "optuna", "typer"):
        installed = Version(metadata.version(name)).public
        assert installed == pins[canonicalize_name(name)], (name, installed)


def test_setup_installs_with_the_constraints() -> None:
    setup = (ROOT / "scripts" / "setup.sh").read_text()
    lines = setup.splitlines()
    installs = [ln for ln in lines if "pip install" in ln and "--upgrade pip" not in ln]
    assert installs and all("-c constraints.txt" in ln for ln in installs), installs
