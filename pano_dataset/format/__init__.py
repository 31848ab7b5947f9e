"""How datasets are stored: frame features and their keys, the LeRobot v3.0 writer, pano's
manifest and dataset card, and the MCAP raw logs."""
