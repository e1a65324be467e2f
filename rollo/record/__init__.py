"""Recordings: the Rerun sink and what goes into it, and reading recordings back.

``paths`` (entity paths, the timeline, application ids: defined once), ``sink`` (the file, the
stream, the lock), the array-in logging of ``live_log``, ``pose_log``, ``filter_log`` and
``summary_log``, ``rrd_file`` (whole messages to a partial file, renamed at the end), ``reader``
and ``inputs`` (a recording's streams as arrays, read in a forked child).
"""
