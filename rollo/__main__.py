"""``python -m rollo`` is the ``rollo`` command."""

from rollo.cli.main import main

main()
