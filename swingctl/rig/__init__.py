"""Trials on a rig: the backend from the recipe, the trial plan, workers, Ray, one stage.

The only package that builds a backend; it imports the sim backend only when asked for it."""
