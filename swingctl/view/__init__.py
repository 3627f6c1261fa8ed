"""Recordings and datasets in the Rerun viewer: replaying a dataset, serving, opening.

Reads what record/ and data/ wrote; runs no rig and no model."""
