"""The ``rollo`` command: click commands only (``main`` lists them); each turns its options into
typed settings and calls its run in ``rollo.run``."""
