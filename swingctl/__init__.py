"""swingctl: tactile in-hand exploration and swing-up experiments, after SwingBot (IROS 2020)."""

__version__ = "0.1.0"
