"""Many workers, one PostgreSQL study: real `swingctl sweep` processes, a real server.

Each test gets its own database (created and dropped here). Heartbeats are shortened to a
1 s interval and a 3 s grace period through the command's hidden --heartbeat option.
"""

from __future__ import annotations

import json
import multiprocessing
import signal
import subprocess
import time
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from swingctl.sweep.study import open_storage, with_driver
from tests.sweep_support import (
    ROOT,
    cli_args,
    cli_env,
    fresh_database,
    make_dataset,
    recipe_text,
    require_postgres,
    run_sweep_cli,
)

pytestmark = pytest.mark.postgres
HEARTBEAT = "1,3"


@pytest.fixture
def db_url():
    with fresh_database(require_postgres()) as url:
        yield url


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("sweep-pg")
    recipe = root / "tiny.toml"
    recipe.write_text(recipe_text())
    return make_dataset(root / "data"), recipe


def _args(recipe: Path, data: Path, url: str, out: Path, trials: int) -> list[object]:
    return [
        "sweep",
        recipe,
        "--study",
        "shared",
        "--trials",
        trials,
        "--dataset",
        data,
        "--storage",
        url,
        "--out",
        out,
        "--heartbeat",
        HEARTBEAT,
        "--json",
    ]


def _start(args: list[object], home: Path) -> subprocess.Popen:
    return subprocess.Popen(
        cli_args(*args),
        cwd=ROOT,
        env=cli_env(home),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _trials(url: str) -> list[optuna.trial.FrozenTrial]:
    study = optuna.load_study(study_name="shared", storage=with_driver(url))
    return study.get_trials(deepcopy=False)


def _finished(trials) -> list[optuna.trial.FrozenTrial]:
    return [t for t in trials if t.state in (TrialState.COMPLETE, TrialState.PRUNED)]


def _open_after(barrier, url: str, results) -> None:
    barrier.wait()
    try:
        open_storage(url, (60, 120))
        results.put("ok")
    except Exception as exc:
        results.put(str(exc))


@pytest.mark.parametrize("attempt", range(3))
def test_workers_that_start_together_on_a_fresh_database_all_open_it(db_url, attempt):
    # Without the schema lock 9 of 10 such starts failed here ("duplicate key value violates
    # unique constraint pg_type_typname_nsp_index", or "relation studies already exists").
    ctx = multiprocessing.get_context("fork")
    barrier, results = ctx.Barrier(4), ctx.Queue()
    procs = [ctx.Process(target=_open_after, args=(barrier, db_url, results)) for _ in range(4)]
    for p in procs:
        p.start()
    outcomes = [results.get(timeout=60) for _ in procs]
    for p in procs:
        p.join(timeout=10)
    assert outcomes == ["ok"] * 4


def test_two_workers_share_one_study(tmp_path, tiny, home, db_url):
    data, recipe = tiny
    workers = [_start(_args(recipe, data, db_url, tmp_path / f"w{k}", 6), home) for k in (0, 1)]
    outs = [w.communicate(timeout=120) for w in workers]
    for w, (_, err) in zip(workers, outs, strict=True):
        assert w.returncode == 0, err
    results = [json.loads(o) for o, _ in outs]
    trials = _trials(db_url)
    done = _finished(trials)
    assert len(done) == 6  # the study's N, not N per worker
    assert not [t for t in trials if t.state in (TrialState.RUNNING, TrialState.WAITING)]
    assert len({t.number for t in done}) == 6
    # no parameter set was evaluated twice (each trial was run by exactly one worker)
    assert len({json.dumps(t.params, sort_keys=True) for t in done}) == 6
    ran = [r["trials_run_here"] for r in results]
    assert all(n >= 1 for n in ran) and sum(ran) == len(trials), ran
    surplus = [t for t in trials if t.state == TrialState.FAIL]
    assert all(t.user_attrs.get("surplus") for t in surplus)  # only a simultaneous last start
    assert all((tmp_path / f"w{k}" / "best.toml").is_file() for k in (0, 1))


def test_a_killed_worker_s_trial_fails_and_is_retried(tmp_path, tiny, home, db_url):
    data, recipe = tiny
    slow = tmp_path / "slow.toml"  # longer trials: the kill lands mid-trial
    slow.write_text(
        recipe_text()
        .replace("epochs = {low = 2, high = 3}", "epochs = 8")
        .replace("patience = 3", "patience = 8")
    )
    victim = _start(_args(slow, data, db_url, tmp_path / "victim", 3), home)
    deadline, running = time.time() + 60, None
    try:
        while time.time() < deadline and running is None:
            time.sleep(0.2)
            try:
                trials = _trials(db_url)
            except KeyError:  # the study does not exist yet
                continue
            running = next(
                (t for t in trials if t.state == TrialState.RUNNING and t.intermediate_values),
                None,
            )
        assert running is not None, victim.stderr.read() if victim.poll() is not None else ""
    finally:
        victim.send_signal(signal.SIGKILL)
        victim.wait()
    killed = running.number
    res = run_sweep_cli(*_args(slow, data, db_url, tmp_path / "rescuer", 3), home=home)
    assert res.returncode == 0, res.stderr
    trials = {t.number: t for t in _trials(db_url)}
    assert trials[killed].state == TrialState.FAIL  # by the heartbeat, not by its worker
    retries = [t for t in trials.values() if t.system_attrs.get("failed_trial") == killed]
    assert len(retries) == 1
    assert retries[0].state in (TrialState.COMPLETE, TrialState.PRUNED)
    assert retries[0].params == trials[killed].params
    assert len(_finished(trials.values())) == 3
    assert not [t for t in trials.values() if t.state in (TrialState.RUNNING, TrialState.WAITING)]
    # the study stays usable: one more trial, asked of a fresh worker
    res = run_sweep_cli(*_args(slow, data, db_url, tmp_path / "more", 4), home=home)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["trials_run_here"] == 1
