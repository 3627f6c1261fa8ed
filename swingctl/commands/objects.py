"""`swingctl objects RECIPE`: the recipe's template objects, their properties and their split."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from swingctl.commands.options import JsonOpt
from swingctl.common import console

if TYPE_CHECKING:
    from rich.console import JustifyMethod


def register(app: typer.Typer) -> None:
    app.command("objects")(objects_command)


def objects_command(
    recipe: Annotated[Path, typer.Argument(help="Recipe TOML file")],
    json: JsonOpt = False,
) -> None:
    """List the recipe's objects: id, material, mu, thickness, mass, centre of mass, inertia,
    split; on the sim, each specimen's actual values beside the nominal ones."""
    from rich.table import Table

    from swingctl.config import recipe as recipes
    from swingctl.rig.objects import gel_line, object_rows

    r = recipes.load(recipe)
    rows = object_rows(r)
    if json:
        console.print_json(rows)
        return
    t = Table(title=f"objects of {r.name} ({len(rows)})", title_justify="left", caption=gel_line(r))
    properties = ("mu", "thickness_mm", "mass_g", "com_mm", "moi_gm2")
    columns: tuple[tuple[str, JustifyMethod], ...] = (
        ("object_id", "left"),
        ("material", "left"),
        *((p, "right") for p in properties),
        ("split", "left"),
    )
    for col, justify in columns:
        t.add_column(
            col.replace("_g", " g").replace("_mm", " mm").replace("moi gm2", "moi g·m²"),
            justify=justify,
            no_wrap=col in ("object_id", "material", "split"),  # the values wrap instead
        )
    for row in rows:
        actual = row.get("actual")
        cells = [
            f"{row['nominal'][p]:g} -> {actual[p]:g}" if actual else f"{row['nominal'][p]:g}"
            for p in properties
        ]
        t.add_row(row["object_id"], row["material"], *cells, row["split"])
    console.out.print(t)
