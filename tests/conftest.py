"""Shared fixtures: recipes, a temporary HOME for the Rerun CLI, small collected datasets."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RECIPES = ROOT / "recipes"
SHARED = ROOT.parent / "shared"
SWINGCTL = [sys.executable, "-m", "swingctl"]


@pytest.fixture(scope="session")
def paper_recipe():
    from swingctl.config.recipe import load

    return load(RECIPES / "paper.toml")


@pytest.fixture(scope="session")
def smoke_recipe():
    from swingctl.config.recipe import load

    return load(RECIPES / "smoke.toml")


def as_in_a_terminal() -> None:
    """A `preexec_fn` for a child that a test interrupts: SIGINT as a foreground command gets
    it. A shell starts background jobs (`pytest &`) with SIGINT ignored, which their children
    inherit, and Python then installs no KeyboardInterrupt handler: Ctrl-C would do nothing."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):  # nohup ignores SIGHUP, too
        signal.signal(sig, signal.SIG_DFL)


def clean_env(home: Path) -> dict[str, str]:
    """The environment for a subprocess: a temporary HOME, no analytics, no shader cache."""
    env = dict(os.environ)
    env.update(
        HOME=str(home),
        RERUN_ANALYTICS="0",
        RERUN_DISABLE_ANALYTICS="1",
        MESA_SHADER_CACHE_DIR=str(home / "mesa"),
        XDG_CACHE_HOME=str(home / ".cache"),
        XDG_CONFIG_HOME=str(home / ".config"),
        XDG_DATA_HOME=str(home / ".local" / "share"),
    )
    return env


@pytest.fixture
def home(tmp_path_factory) -> Path:
    h = tmp_path_factory.mktemp("home")
    (h / ".config" / "rerun").mkdir(parents=True)
    (h / ".config" / "rerun" / "analytics.json").write_text('{"analytics_enabled": false}')
    return h


def run_cli(args: list[str], home: Path, cwd: Path | None = None, timeout: float = 300):
    return subprocess.run(
        [*SWINGCTL, *map(str, args)],
        cwd=cwd or ROOT,
        env=clean_env(home),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def rerun_cli() -> list[str]:
    exe = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")
    assert exe, "the rerun CLI comes with rerun-sdk"
    return [exe]


@pytest.fixture(scope="session")
def tiny_recipe_file(tmp_path_factory) -> Path:
    """Two objects x 4 trials: a collect that takes a few seconds."""
    text = (
        (RECIPES / "smoke.toml")
        .read_text()
        .replace("trials_per_object = 12", "trials_per_object = 4")
    )
    path = tmp_path_factory.mktemp("recipes") / "tiny.toml"
    path.write_text(text.replace('name = "smoke"', 'name = "tiny"'))
    return path


@pytest.fixture(scope="session")
def tiny_dataset(tiny_recipe_file, tmp_path_factory) -> tuple[Path, Path]:
    """A collected tiny dataset and its recording (session-wide: several tests read it)."""
    out = tmp_path_factory.mktemp("data") / "tiny"
    rec = out.parent / "tiny.rrd"
    h = tmp_path_factory.mktemp("home-tiny")
    res = run_cli(["collect", tiny_recipe_file, "--out", out, "--recording", rec, "--json"], h)
    assert res.returncode == 0, res.stderr
    return out, rec
