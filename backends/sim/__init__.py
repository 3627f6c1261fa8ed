"""The MuJoCo rig and its GelSight marker model. Never imports backends.hardware."""
