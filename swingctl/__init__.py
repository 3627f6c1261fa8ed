"""swingctl: tactile in-hand exploration and swing-up experiments, after SwingBot (IROS 2020).

Importing it pins the numerics policy's environment (`stages.numerics`: torch's, MKL's and
oneDNN's code paths) before anything imports torch: the one place every command, test and
spawned training worker passes through first."""

from stages.numerics import pin_environment

__version__ = "0.1.0"

pin_environment()
