"""Rewrite the shipped .rbl files from the blueprint code."""

from rollo.blueprints import write_all

for path in write_all():
    print(path)
