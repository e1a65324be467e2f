"""Motion capture: the preprocessor (mocap samples → filter measurements)."""
