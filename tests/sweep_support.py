"""Helpers of the sweep tests: a tiny synthetic dataset + recipe, PostgreSQL databases, the CLI.

The dataset's objects are real recipe objects (3 handles x 3 disks), so the sweep's recipe
validates; the final angle is a sigmoid of the width whose midpoint moves with the object's
mass and centre of mass, which the tilt field shows. Six shake frames keep training fast.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from swingctl.data.dataset import write_shard
from swingctl.data.schema import SCHEMA_VERSION, SPECIMEN_COLUMNS, write_json

ROOT = Path(__file__).resolve().parents[1]
MATERIALS = ("foam", "tape", "plastic")
DISKS = ((3.7, 70.0), (7.3, 115.0), (14.5, 160.0))
UNSEEN = ["foam-7.3g@115mm", "plastic-14.5g@160mm"]
# Tiny networks and few epochs: one fold trains in well under a second.
TRAIN = """
[train]
epochs = 3
patience = 3
batch_size = 32
lr = 0.003
conv_channels = [4, 4, 4]
tilt_dim = 8
frame_dim = 8
fusion_dim = 8
fusion_hidden = 16
predictor_hidden = 16
dropout = 0.0
"""
SWEEP = """
[sweep]
ensemble = 2
pruner_startup_trials = 2
pruner_warmup_steps = 1

[sweep.model]
lr = {low = 0.001, high = 0.01, log = true}
tilt_dim = {choices = [4, 8]}
frame_dim = 8
fusion_dim = {choices = [4, 8]}
fusion_hidden = 16
predictor_hidden = {choices = [8, 16]}
dropout = {low = 0.0, high = 0.2}
batch_size = 32
epochs = {low = 2, high = 3}

[sweep.sampling]
candidates = {low = 10, high = 200, log = true}
"""


def recipe_text(extra: str = "", sweep: str = SWEEP) -> str:
    disks = ", ".join(f"[{g}, {p}]" for g, p in DISKS)
    return f"""name = "sweeptiny"
seed = 0
trials_per_object = 12

[objects]
materials = [{", ".join(f'"{m}"' for m in MATERIALS)}]
disks = [{disks}]

[splits]
unseen_test_objects = [{", ".join(f'"{o}"' for o in UNSEEN)}]

[shake]
frames = 6

[swing]
width_range_mm = [5.0, 9.7]

[deploy]
candidates = 100
ensemble = 2
{TRAIN}{sweep}{extra}"""


def make_dataset(root: Path, trials: int = 12, seed: int = 0, scramble: set[str] = frozenset()):
    """Write the synthetic dataset; objects in `scramble` get random angles and fields."""
    rng = np.random.default_rng(seed)
    noise = np.random.default_rng(seed + 99)
    yy, xx = np.mgrid[0:12, 0:14]
    pattern = np.stack([(xx - 6.5) / 7, (yy - 5.5) / 6], axis=-1).astype(np.float32)
    rows, tid = [], 0
    for m_i, material in enumerate(MATERIALS):
        for grams, mm in DISKS:
            oid = f"{material}-{grams}g@{mm:.0f}mm"
            mass, com = 0.0156 + grams / 1000, mm / 1000 * grams / (grams + 15.6) + 0.05
            for _ in range(trials):
                width = rng.uniform(5.0, 9.7)
                mid = 6.0 + 150 * (mass - 0.019) + 8 * (com - 0.08) + 0.4 * m_i
                angle = 20 + 170 / (1 + np.exp(-(width - mid) / 0.5)) + rng.normal(0, 3)
                tilt = rng.normal(0, 0.02, (3, 12, 14, 2)).astype(np.float32)
                for a, deg in enumerate((0, 20, 45)):
                    tilt[a] += 40 * mass * com * 10 * np.sin(np.radians(deg)) * pattern
                t = np.arange(6)[:, None, None, None]
                shake = (0.1 + 0.2 * m_i) * np.sin(t) * pattern[None]
                shake = shake + rng.normal(0, 0.02, shake.shape)
                if oid in scramble:  # other values, same random stream for everyone else
                    angle = noise.uniform(0, 200)
                    tilt = noise.normal(0, 1, tilt.shape).astype(np.float32)
                    shake = noise.normal(0, 1, shake.shape)
                rows.append(
                    {
                        "trial_id": tid,
                        "object_id": oid,
                        "seed": tid,
                        "friction": material,
                        "mu": 0.5,
                        "mass_kg": mass,
                        "com_m": com,
                        "moi_kgm2": mass * com**2,
                        "width_mm": width,
                        "final_angle_deg": float(angle),
                        "outcome": "ok",
                        "grasp_offset_mm": 0.0,
                        "contact_mu": 0.5,
                        "steps": 100,
                        **dict.fromkeys(SPECIMEN_COLUMNS, float("nan")),  # no specimen here
                        "tilt": tilt,
                        "shake": shake.astype(np.float32),
                    }
                )
                tid += 1
    write_shard(root, 0, rows, 6)
    recipe = {
        "name": "sweeptiny",
        "seed": 0,
        "splits": {"seen_test_fraction": 0.1, "unseen_test_objects": UNSEEN},
        "swing": {"width_range_mm": [5.0, 9.7]},
    }
    write_json(root / "manifest.json", {"schema_version": SCHEMA_VERSION, "recipe": recipe})
    return root


# --- the CLI, with `sweep` mounted whether or not swingctl/cli.py mounts it yet ----------------

LAUNCH = (
    "import sys; from swingctl import cli; from swingctl.commands import sweep; "
    "names = [c.name for c in cli.app.registered_commands]; "
    "'sweep' in names or sweep.register(cli.app); sys.argv[0] = 'swingctl'; cli.main()"
)


def cli_args(*args: object) -> list[str]:
    return [sys.executable, "-c", LAUNCH, *map(str, args)]


def cli_env(home: Path, **extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        HOME=str(home),
        RERUN_ANALYTICS="0",
        OMP_NUM_THREADS="1",
        MKL_NUM_THREADS="1",
        PYTHONPATH=str(ROOT),
        **extra,
    )
    return env


def run_sweep_cli(*args: object, home: Path, timeout: float = 120, **env: str):
    return subprocess.run(
        cli_args(*args),
        cwd=ROOT,
        env=cli_env(home, **env),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


# --- PostgreSQL ------------------------------------------------------------------------------


def postgres_url() -> str | None:
    url = os.environ.get("SWINGCTL_TEST_POSTGRES_URL")
    env_file = ROOT / ".services.env"
    if not url and env_file.is_file():
        for line in env_file.read_text().splitlines():
            key, _, value = line.partition("=")
            if key.strip() == "SWINGCTL_TEST_POSTGRES_URL":
                url = value.strip()
    return url or None


def require_postgres() -> str:
    """The server URL, or skip (fail under SWINGCTL_REQUIRE_SERVICES=1) with the reason."""
    url = postgres_url()
    reason = None
    if url is None:
        reason = "no SWINGCTL_TEST_POSTGRES_URL (run scripts/services.sh)"
    else:
        try:
            import psycopg2

            psycopg2.connect(url, connect_timeout=5).close()
        except Exception as exc:
            reason = f"PostgreSQL at {url} unreachable: {str(exc).strip().splitlines()[0]}"
    if reason is not None:
        if os.environ.get("SWINGCTL_REQUIRE_SERVICES") == "1":
            pytest.fail(reason)
        pytest.skip(reason)
    return url


@contextlib.contextmanager
def fresh_database(server_url: str) -> Iterator[str]:
    """A new, empty database on the server for one test; dropped afterwards."""
    import psycopg2

    name = f"sweep_test_{uuid.uuid4().hex[:12]}"
    base, _, _ = server_url.rpartition("/")
    conn = psycopg2.connect(server_url)
    conn.autocommit = True
    try:
        with conn.cursor() as cur:
            cur.execute(f'CREATE DATABASE "{name}"')
        yield f"{base}/{name}"
    finally:
        with conn.cursor() as cur:
            cur.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        conn.close()
