"""A dataset in other formats (today LeRobotDataset v3.0); reads datasets and recipes, runs no
rig and no model, and imports no exporter's own library at run time (pyarrow writes it)."""
