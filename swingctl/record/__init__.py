"""The one Rerun convention: recordings, their blueprint, their levels.

Knows no recipe: callers hand it rows, stage results and settings."""
