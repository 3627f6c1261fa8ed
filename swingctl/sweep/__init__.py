"""Optuna over the model and the width sampling: the space, the objective, the study.

With swingctl.sysid (its CMA-ES), the only packages that import optuna."""
