"""Robot models shipped with hmpc: an MJCF file and a ``.robot.yaml`` metadata file each."""
