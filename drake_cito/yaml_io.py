"""Typed YAML files: a dataclass's defaults overridden by a file, then by keywords."""

import dataclasses
from pathlib import Path

from drake_cito.errors import InputError


def load_dataclass(defaults, filename, label: str, **overrides):
    """`defaults` overridden by the YAML file (if any) and the keywords.

    Raises InputError (a ValueError) naming the file for a missing or malformed file, an unknown
    key or a value of the wrong type.
    """
    from pydrake.common.yaml import yaml_load_typed

    obj = defaults
    if filename is not None:
        path = Path(filename)
        if not path.is_file():
            raise InputError(f"{label} file {path} does not exist")
        try:
            obj = yaml_load_typed(schema=type(defaults), filename=str(path), defaults=obj)
        except Exception as e:  # yaml syntax and schema errors alike
            msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise InputError(f"{label} file {path}: {msg}") from None
    if overrides:
        obj = dataclasses.replace(obj, **overrides)
    return obj


def dump_yaml(obj) -> str:
    """YAML text of a task or settings dataclass (reloadable with yaml_load_typed)."""
    from pydrake.common.yaml import yaml_dump_typed

    return yaml_dump_typed(obj)
