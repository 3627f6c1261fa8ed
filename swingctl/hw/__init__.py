"""Operator tools for the real robot: bus check, calibration, marker tracking.

Talks to backends.hardware directly; knows no recipe and no dataset."""
