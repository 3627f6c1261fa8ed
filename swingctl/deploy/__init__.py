"""The trained model on the rig: one swing-up, Table III, the latency study.

Above rig/ and learn/: it loads a run folder and runs trials with the width the model chooses."""
