"""Package discovery; everything else is in pyproject.toml.

Every package under drake_cito/ is found (a new subpackage needs no listing here), and
the repository's models/ folder ships as drake_cito.models (package-dir in pyproject).
"""

from setuptools import find_packages, setup

setup(packages=find_packages(include=["drake_cito", "drake_cito.*"]) + ["drake_cito.models"])
