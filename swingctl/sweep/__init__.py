"""Optuna over the model and the width sampling: the space, the objective, the study.

The only package that imports optuna."""
