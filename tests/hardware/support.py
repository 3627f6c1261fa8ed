"""Constants shared by the hardware tests."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data" / "gelsight-mini"
# small timeouts keep missing-servo tests fast; a little slack for two busy shared cores
LATENCY_MS = 4.0
