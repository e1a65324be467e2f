"""Files in and out, pure: the 2016 package's EKF runs and mocap logs (``rollo2016``), MRCLAM
datasets (``mrclam``), TUM trajectories (``tum``), and a replay's input as arrays whatever its
format (``inputs``)."""
