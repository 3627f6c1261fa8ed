"""Deploy: the width choice, the sampling settings, unreachable targets, `swingctl swing`."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from stages.deploy import DeploySettings, candidate_widths, choose
from tests.conftest import run_cli

RNG = np.random.default_rng(3)


@pytest.mark.parametrize("target", [10.0, 45.0, 90.0, 135.0, 180.0])
def test_chosen_width_minimises_the_predicted_error(target):
    widths = np.linspace(5.0, 9.7, 500)
    preds = np.cumsum(RNG.uniform(0.0, 1.0, 500)) * 0.4 + RNG.normal(0, 2.0, 500)
    d = choose(widths, preds, target, DeploySettings())
    errors = np.abs(preds - target)
    assert errors[d.index] == errors.min()
    assert d.width_mm == widths[d.index] and d.predicted_angle_deg == preds[d.index]


def test_confident_strategy_trades_error_for_predictability():
    widths = np.array([6.0, 7.0, 8.0])
    preds = np.array([89.5, 92.0, 150.0])
    spread = np.array([20.0, 1.0, 1.0])
    closest = choose(widths, preds, 90.0, DeploySettings(strategy="closest"), spread)
    confident = choose(widths, preds, 90.0, DeploySettings(strategy="confident", risk=1.0), spread)
    assert closest.width_mm == 6.0 and confident.width_mm == 7.0
    assert confident.spread_deg == 1.0


def test_sampling_settings_are_honoured():
    rng = np.random.default_rng(0)
    u = candidate_widths(DeploySettings(candidates=37), (5.0, 9.7), rng)
    assert len(u) == 37 and u[0] == 5.0 and u[-1] == 9.7 and np.allclose(np.diff(u), 4.7 / 36)
    r = candidate_widths(DeploySettings(candidates=200, sampling="random"), (5.0, 9.7), rng)
    assert len(r) == 200 and r.min() >= 5.0 and r.max() <= 9.7 and np.all(np.diff(r) >= 0)
    assert len(np.unique(np.round(np.diff(r), 6))) > 10  # not a grid
    narrow = candidate_widths(
        DeploySettings(candidates=11, width_range_mm=(6.0, 7.0)), (5.0, 9.7), rng
    )
    assert narrow[0] == 6.0 and narrow[-1] == 7.0
    clipped = candidate_widths(
        DeploySettings(candidates=5, width_range_mm=(1.0, 20.0)), (5.0, 9.7), rng
    )
    assert clipped[0] == 5.0 and clipped[-1] == 9.7


def test_a_target_the_rig_cannot_reach_is_reported():
    widths = np.linspace(5.0, 9.7, 100)
    preds = np.linspace(10.0, 120.0, 100)
    assert not choose(widths, preds, 180.0, DeploySettings()).reachable
    assert choose(widths, preds, 100.0, DeploySettings()).reachable


@pytest.fixture(scope="module")
def combined_run(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "combined-unseen"
    home = tmp_path_factory.mktemp("home-train")
    res = run_cli(
        [
            "train",
            tiny_dataset[0],
            "--variant",
            "combined",
            "--split",
            "unseen",
            "--out",
            out,
            "--epochs",
            "2",
            "--no-record",
        ],
        home,
    )
    assert res.returncode == 0, res.stderr
    return out


def test_swing_command_explores_chooses_and_reports(combined_run, home, tmp_path):
    rec = tmp_path / "swing.rrd"
    res = run_cli(
        ["swing", "--run", combined_run, "--target", "90", "--recording", rec, "--json"], home
    )
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    for key in ("width_mm", "predicted_angle_deg", "achieved_angle_deg", "error_deg"):
        assert isinstance(out[key], float)
    assert 5.0 <= out["width_mm"] <= 9.7
    assert out["error_deg"] == pytest.approx(abs(out["achieved_angle_deg"] - 90.0), abs=1e-2)
    assert out["object_id"] == "foam-14.5g@160mm"  # the recipe's unseen test object
    assert rec.stat().st_size > 10_000


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--target", "250"], "outside 0-200"),
        (["--target", "-5"], "outside 0-200"),
        (["--target", "90", "--object", "glass-1g@1mm"], "unknown object"),
        (["--target", "90", "--variant", "tilt"], "not 'tilt'"),
        (["--target", "90", "--run", "{missing}"], "no such run folder"),
    ],
)
def test_bad_input_never_moves_the_robot(
    args, message, combined_run, tmp_path, monkeypatch, capsys
):
    import swingctl.rig.factory as factory
    from swingctl import cli

    def robot_moved(*a, **k):
        raise AssertionError("the robot was built (and would have moved)")

    monkeypatch.setattr(factory, "make_backend", robot_moved)
    argv = ["swing", "--run", str(combined_run), "--no-record", *args]
    argv = [a.replace("{missing}", str(tmp_path / "nope")) for a in argv]
    monkeypatch.setattr("sys.argv", ["swingctl", *argv])
    with pytest.raises(SystemExit) as exc:
        cli.main()
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_a_run_of_another_kind_is_refused(tiny_dataset, tmp_path, home):
    pp = tmp_path / "pp-unseen"
    res = run_cli(
        [
            "train",
            tiny_dataset[0],
            "--variant",
            "pp",
            "--split",
            "unseen",
            "--out",
            pp,
            "--epochs",
            "1",
            "--no-record",
        ],
        home,
    )
    assert res.returncode == 0, res.stderr
    res = run_cli(["swing", "--run", pp, "--target", "90", "--no-record"], home)
    assert res.returncode == 2 and "cannot choose a swing width" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_cli_runner_is_importable():
    from swingctl.cli import app

    assert CliRunner().invoke(app, ["swing", "--help"]).exit_code == 0
