"""The commands: parse, call one library function, render. Commands never call each other.

What several commands share lives in options.py (typer options), recorder.py (the command's
recording) and render.py (tables and plans drawn the same way by more than one command)."""
