"""`swingctl objects RECIPE`: the recipe's template objects, their properties and their split."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from swingctl import console
from swingctl.commands.options import JsonOpt

if TYPE_CHECKING:
    from rich.console import JustifyMethod


def register(app: typer.Typer) -> None:
    app.command("objects")(objects_command)


def objects_command(
    recipe: Annotated[Path, typer.Argument(help="Recipe TOML file")],
    json: JsonOpt = False,
) -> None:
    """List the recipe's objects: id, material, mass, centre of mass, inertia, split."""
    from rich.table import Table

    from swingctl import recipe as recipes
    from swingctl.object_table import object_rows

    r = recipes.load(recipe)
    rows = object_rows(r)
    if json:
        console.print_json(rows)
        return
    t = Table(title=f"objects of {r.name} ({len(rows)})", title_justify="left")
    columns: tuple[tuple[str, JustifyMethod], ...] = (
        ("object_id", "left"),
        ("material", "left"),
        ("mu", "right"),
        ("mass_g", "right"),
        ("com_mm", "right"),
        ("moi_gm2", "right"),
        ("split", "left"),
    )
    for col, justify in columns:
        t.add_column(
            col.replace("_g", " g").replace("_mm", " mm").replace("moi gm2", "moi g·m²"),
            justify=justify,
        )
    for row in rows:
        t.add_row(*(str(v) for v in row.values()))
    console.out.print(t)
