"""The real robot (Dynamixel arm, GelSight camera) and its servo emulator.

Never imports backends.sim."""
