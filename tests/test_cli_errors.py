"""Every command's bad input, typer's usage errors included, ends the same way: one line on
stderr, `swingctl: error: ...`, exit code 2, no traceback. And the help reads right: choices
shown, no `<bool>` beside a flag, defaults shown, no help text eaten as rich markup."""

from __future__ import annotations

import re

import pytest

from tests.conftest import RECIPES, run_cli

SMOKE = RECIPES / "smoke.toml"

# (arguments, a fragment the one line must hold)
BAD_INPUT = [
    (["collect"], "Missing argument 'recipe'"),
    (["collect", SMOKE, "--workers", "x"], "'--workers'"),
    (["collect", SMOKE, "--bogus"], "No such option: --bogus"),
    (["collect", "nope.toml"], "nope.toml: no such recipe file"),
    (["collect", SMOKE, "--record-level", "big"], "'summary', 'frames', 'full'"),
    (["collect", SMOKE, "--objects", "foam-7g"], "did you mean foam-7.3g@115mm"),
    (["stage", "spin"], "'grasp', 'tilt', 'shake', 'swing', 'reset', 'scene'"),
    (["stage", "swing", "--recipe", SMOKE], "stage swing needs --width"),
    (["stage", "tilt", "--recipe", SMOKE, "--object", "tape-7g"], "did you mean tape-7.3g@115mm"),
    (["train", "nodata", "--variant", "combined", "--split", "seen", "--out", "x"], "nodata"),
    (["train", "nodata", "--variant", "best", "--split", "seen", "--out", "x"], "'--variant'"),
    (["eval", "nodata", "--runs", "x", "--out", "y"], "nodata"),
    (["reproduce", "nope.toml"], "nope.toml"),
    (["swing", "--run", "nope", "--target", "300"], "outside 0-200"),
    (["swing", "--run", "nope", "--target", "90", "--strategy", "best"], "'--strategy'"),
    (["eval-swing", SMOKE, "--run", "nope"], "combined-unseen"),
    (["eval-swing", SMOKE, "--run", "nope", "--latency-sweep", "10,abc"], "'abc' is not a number"),
    (["eval-swing", SMOKE, "--run", "nope", "--latency-sweep", "2000"], "outside 0-1000"),
    (["eval-swing", SMOKE, "--run", "nope", "--rates", "100"], "needs --latency-sweep"),
    (["sweep", SMOKE, "--study", "s", "--trials", "0"], "'--trials'"),
    (["sweep", SMOKE, "--study", "s", "--trials", "1", "--space", "all"], "'--space'"),
    (["view", "nope.rrd"], "nope.rrd"),
    (["hw", "check", "--bogus"], "--bogus"),
    (["hw", "track", "nope.mp4", "--out", "x.npy"], "nope.mp4"),
    (["objects", "nope.toml"], "nope.toml"),
    (["objects", SMOKE, "--json", "--bogus"], "--bogus"),
    (["nope"], "No such command 'nope'"),
]


@pytest.mark.parametrize(
    ("args", "fragment"), BAD_INPUT, ids=[" ".join(map(str, a[:2])) for a, _ in BAD_INPUT]
)
def test_bad_input_is_one_line_and_exit_2(args, fragment, home, tmp_path) -> None:
    r = run_cli(args, home, cwd=tmp_path, timeout=60)
    lines = r.stderr.splitlines()
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("swingctl: error: "), r.stderr
    assert fragment in lines[0], r.stderr
    assert "Traceback" not in r.stdout + r.stderr
    assert not list(tmp_path.iterdir()), "bad input wrote nothing"


def _help(args: list[str], home) -> str:
    r = run_cli([*args, "--help"], home, timeout=60)
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_help_shows_choices_and_defaults_and_no_bool(home, monkeypatch) -> None:
    monkeypatch.setenv("COLUMNS", "200")  # one help line per option
    helps = {
        c: _help(c.split(), home)
        for c in ("collect", "stage", "train", "swing", "sweep", "objects", "hw check")
    }
    for command, text in helps.items():
        assert "<bool>" not in text, command
    assert "<seen|unseen>" in helps["train"]
    assert "<none|pp|tilt|shake|combined|end-to-end>" in helps["train"]
    assert "<summary|frames|full>" in helps["collect"]
    assert "<grasp|tilt|shake|swing|reset|scene>" in helps["stage"]
    assert "<closest|confident>" in helps["swing"]
    assert "<model|sampling|both>" in helps["sweep"]
    assert re.search(r"--workers.*\[default: 1\]", helps["collect"])
    assert re.search(r"--recipe.*\[default: recipes/smoke.toml\]", helps["stage"])
    # rich markup ate `[sweep]` once ("its  is the space")
    assert "its [sweep] table is the space" in helps["sweep"]
    assert "the [train] model, the [deploy] sampling" in helps["sweep"]


def test_no_help_text_is_eaten_as_markup() -> None:
    """Every `[word]` in a help text is escaped (`\\[word]`), or rich drops it as a style."""
    from typer.main import get_command

    from swingctl.cli import _mount_hw, app

    _mount_hw(["hw"])  # the real `hw` group, as `swingctl hw ...` mounts it

    def walk(cmd, path):
        for p in cmd.params:
            text = getattr(p, "help", None) or ""
            bad = re.findall(r"(?<!\\)\[[a-z_.]+\]", text)
            assert not bad, (path, p.name, bad)
        for name, sub in getattr(cmd, "commands", {}).items():
            walk(sub, f"{path} {name}")

    walk(get_command(app), "swingctl")
    _mount_hw([])


def test_ctrl_c_inside_a_compiled_callback_is_an_interrupt(monkeypatch, capsys) -> None:
    """Ctrl-C while numba loads the gel contact's cached solve comes out as a SystemError
    raised from the KeyboardInterrupt (seen in CI, mid `eval-swing`): it exits as Ctrl-C
    does, 130 and one line, not a traceback."""
    from backends.sim import contact
    from swingctl import cli

    def interrupted(*args: object) -> None:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError(
                "CPUDispatcher(_solve) returned a result with an exception set"
            ) from exc

    monkeypatch.setattr(contact, "_solve", interrupted)
    with pytest.raises(SystemExit) as stop:
        cli.main(["stage", "tilt", "--recipe", str(SMOKE), "--no-record", "--json"])
    assert stop.value.code == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["swingctl: error: interrupted"], err
