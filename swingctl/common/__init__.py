"""What every package may use: the one error users see, the console, run metadata, the journal.

Imports nothing else of swingctl."""
