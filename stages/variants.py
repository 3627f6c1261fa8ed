"""The names the models and the command line share, without torch."""

# Variants that learn (Table I plus the end-to-end property network of Table II).
ANGLE_VARIANTS = ("none", "pp", "tilt", "shake", "combined")
PROPERTY_VARIANTS = ("end-to-end",)
VARIANTS = ANGLE_VARIANTS + PROPERTY_VARIANTS
# The random baseline has no model: `swingctl.learn.metrics.random_angles` draws its predictions.
BASELINES = ("random",)

FRICTIONS = ("foam", "tape", "plastic")
PROPERTIES = ("mass_kg", "com_m", "moi_kgm2")
