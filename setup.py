"""Package discovery: every package under rollo/, and cli/ and blueprints/ (kept at the top of
the repository, as the layout asks) installed as rollo.cli and rollo.blueprints.

pyproject.toml holds everything else; only the package list is computed here, so a new
sub-package can never be left out of a wheel again.
"""

from setuptools import find_packages, setup

#: top-level folder → the import name it installs as
MAPPED = {"cli": "rollo.cli", "blueprints": "rollo.blueprints"}

packages = find_packages(include=["rollo", "rollo.*"])
for folder, name in MAPPED.items():
    packages += [name] + [f"{name}.{sub}" for sub in find_packages(folder)]

setup(packages=packages, package_dir={"rollo": "rollo"} | {name: folder for folder, name in MAPPED.items()})
