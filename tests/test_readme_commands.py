"""The README's command lines work as written: every `swingctl ...` in a fenced ```bash block of
README.md (and of docs/*.md, where the README is being split to) is parsed against the real CLI,
and those that run on the sim in seconds are run, on a smoke-sized recipe in place of the one
written (recipes/*.toml), in a scratch folder.

Run: the commands that need nothing but a recipe (reproduce, collect, objects, stage), each
distinct command line once. Parsed only, not run: those that need an earlier command's output
(train, eval, swing, ...), a robot (`hw`, `--backend hardware`), a display or a server (`view`,
`--storage postgresql://...`), or an hour (`sweep`): their flags and values are still checked,
so a renamed option or a bad choice fails here.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from tests.conftest import ROOT, run_cli

FENCE = re.compile(r"```(?:bash|sh|console)\n(.*?)```", re.S)
RUN = {"reproduce", "collect", "objects", "stage"}


def _docs() -> list[Path]:
    return [p for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))] if p.is_file()]


def readme_commands() -> list[tuple[str, list[str]]]:
    """(where, swingctl arguments) for every swingctl command in a fenced shell block."""
    found = []
    for doc in _docs():
        for block in FENCE.findall(doc.read_text()):
            text = block.replace("\\\n", " ")
            for line in text.splitlines():
                line = line.split(" # ")[0].strip()
                if line.startswith("#"):
                    continue
                for part in re.split(r"&&|;|\|\|", line):
                    try:
                        words = shlex.split(part)
                    except ValueError:
                        continue
                    if words and Path(words[0]).name == "swingctl":
                        found.append((f"{doc.name}: {part.strip()}", words[1:]))
    return found


def _key(args: list[str]) -> tuple[str, ...]:
    """A command line less its output folder: two docs showing the same run, run once."""
    out = [a for i, a in enumerate(args) if a != "--out" and (i == 0 or args[i - 1] != "--out")]
    return tuple(re.sub(r"recipes/[\w.-]+\.toml", "RECIPE", a) for a in out)


COMMANDS = readme_commands()


def test_the_readme_has_commands_to_check() -> None:
    assert any(args[:1] == ["reproduce"] for _, args in COMMANDS), "the README's main job"


@pytest.fixture(scope="module")
def small_recipe(tmp_path_factory) -> Path:
    """The smoke recipe, smaller still: 4 trials per object, one epoch."""
    text = (
        (ROOT / "recipes" / "smoke.toml")
        .read_text()
        .replace("trials_per_object = 12", "trials_per_object = 4")
        .replace("epochs = 6", "epochs = 1")
        .replace("head_epochs = 60", "head_epochs = 5")
        .replace("candidates = 200", "candidates = 50\nensemble = 2")
    )
    path = tmp_path_factory.mktemp("readme") / "smoke-small.toml"
    path.write_text(text)
    return path


def _substitute(args: list[str], recipe: Path) -> list[str]:
    return [str(recipe) if re.fullmatch(r"recipes/[\w.-]+\.toml", a) else a for a in args]


def _rest(ctx) -> list[str]:
    """A group context's unparsed tail: the subcommand and its arguments."""
    return [*getattr(ctx, "_protected_args", []), *ctx.args]


def _parse(args: list[str]) -> None:
    """Resolve the subcommand and parse its arguments as the CLI would, without running it."""
    from typer.main import get_command

    from swingctl.cli import _mount_hw, app

    _mount_hw(args)
    try:
        cmd = get_command(app)
        ctx = cmd.make_context("swingctl", list(args), resilient_parsing=False)
        rest = _rest(ctx)
        while hasattr(cmd, "get_command") and rest:
            sub = cmd.get_command(ctx, rest[0])
            assert sub is not None, f"no command {rest[0]!r}"
            ctx = sub.make_context(rest[0], rest[1:], parent=ctx)
            cmd, rest = sub, _rest(ctx)
    finally:
        _mount_hw([])


@pytest.mark.slow
@pytest.mark.parametrize(("where", "args"), COMMANDS, ids=[w for w, _ in COMMANDS])
def test_readme_command(where, args, small_recipe, tmp_path, home) -> None:
    orig, args = args, _substitute(args, small_recipe)
    _parse(args)  # every command: its options exist, its values are valid
    needs_more = any(
        a.startswith(("postgresql://", "/dev/")) or a in ("hardware", "--ray", "cuda") for a in args
    )  # --ray: a Ray cluster (tests/test_ray_collect.py runs one); cuda: a GPU
    first = next(i for i, (_, a) in enumerate(COMMANDS) if _key(a) == _key(orig))
    if args[0] not in RUN or needs_more or COMMANDS[first][0] != where:
        return
    r = run_cli(args, home, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, (where, r.stderr[-2000:])
    assert "Traceback" not in r.stderr
    if args[0] == "reproduce" and "--json" not in args and "--no-record" not in args:
        check_short_ending(r.stdout, args)


def check_short_ending(stdout: str, args: list[str]) -> None:
    """The main job ends with its findings table, the report's path and one `swingctl view`
    command for the recordings folder, not a list of every recording."""
    out = args[args.index("--out") + 1] if "--out" in args else "runs/experiment"
    lines = stdout.strip().splitlines()
    assert "Findings (the paper's claims, here)" in stdout
    assert lines[-2].startswith("report: ") and f"{out}/report/report.md" in lines[-2]
    assert lines[-1] == f"recordings: swingctl view {out}/recordings"
    assert ".rrd" not in stdout
