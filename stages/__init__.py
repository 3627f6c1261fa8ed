"""The stages of the design card: grasp, tilt, shake, swing, reset, train, deploy.

A stage receives a backend (or arrays) and its settings and returns plain results;
`stages/trial.py` composes a trial of them, once. Imports backends only: nothing of swingctl.
"""
