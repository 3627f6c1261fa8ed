"""The typed recipe: TOML -> frozen pydantic models, with field-level errors.

Imports no optuna, no backend implementation (no MuJoCo), no torch: every worker and every
command reads a recipe, and none should pay for what it does not run."""
