"""The names the models and the command line share, without torch."""

from typing import Any

# Variants that learn (Table I plus the end-to-end property network of Table II).
ANGLE_VARIANTS = ("none", "pp", "tilt", "shake", "combined")
PROPERTY_VARIANTS = ("end-to-end",)
VARIANTS = ANGLE_VARIANTS + PROPERTY_VARIANTS
# The random baseline has no model: `stages.evaluate.random_angles` draws its predictions.
BASELINES = ("random",)

FRICTIONS = ("foam", "tape", "plastic")
PROPERTIES = ("mass_kg", "com_m", "moi_kgm2")


def __getattr__(name: str) -> Any:
    """FIELD_HW: the marker grid (rows, cols), defined once in backends.base; read lazily so
    that the command line's help, which imports this module, needs no numpy."""
    if name == "FIELD_HW":
        from backends.base import FIELD_COLS, FIELD_ROWS

        return (FIELD_ROWS, FIELD_COLS)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
