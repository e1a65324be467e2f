"""Readers and writers of file formats: the 2016 package's files, TUM trajectories."""
