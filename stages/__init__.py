"""The stages of a SwingBot trial and of learning: grasp, tilt, shake, swing, reset, train, deploy.

A stage receives a backend and its settings and returns plain results; it knows nothing of
the CLI, the dataset or the recordings.
"""
