"""Typed YAML files: a dataclass's defaults overridden by a file, then by keywords.

Only what is wrong with the file is bad input (InputError): text that does not parse as
YAML, a key the dataclass does not have, a mapping, list or single value where the field
wants another, a value of the wrong type. Any other exception while loading is a bug and
propagates as it is.
"""

import dataclasses
import typing
from pathlib import Path

from drake_cito.errors import InputError


def load_dataclass(defaults, filename, label: str, **overrides):
    """`defaults` overridden by the YAML file (if any) and the keywords.

    Raises InputError (a ValueError) naming the file for a missing or malformed file, an unknown
    key or a value of the wrong type.
    """
    import yaml
    from pydrake.common.yaml import yaml_load_data, yaml_load_typed

    obj = defaults
    if filename is not None:
        path = Path(filename)
        if not path.is_file():
            raise InputError(f"{label} file {path} does not exist")
        where = f"{label} file {path}"
        try:
            text = path.read_text()
            document = yaml_load_data(text)
        except (UnicodeDecodeError, yaml.YAMLError) as e:  # not text, or not YAML
            raise InputError(f"{where}: {_parse_error(e)}") from None
        _check_shape(document, type(defaults), where, "")
        try:
            obj = yaml_load_typed(schema=type(defaults), data=text, defaults=obj)
        except (RuntimeError, ValueError) as e:  # Drake's loader: a value of the wrong type
            raise InputError(f"{where}: {_first_line(e)}") from None
    if overrides:
        obj = dataclasses.replace(obj, **overrides)
    return obj


def _first_line(e: BaseException) -> str:
    return (str(e).strip().splitlines() or [type(e).__name__])[0]


def _parse_error(e: BaseException) -> str:
    """One line of a YAML parse error: where, and what."""
    mark, problem = getattr(e, "problem_mark", None), getattr(e, "problem", None)
    if mark is not None and problem:
        return f"line {mark.line + 1}, column {mark.column + 1}: {problem}"
    return _first_line(e)


def _kind(value) -> str:
    return {dict: "a mapping", list: "a list", type(None): "nothing"}.get(
        type(value), f"the single value {value!r}")


def _check_shape(value, schema, where: str, name: str) -> None:
    """InputError unless `value` (the parsed YAML of field `name`, "" at the top) has the
    shape `schema` asks for: a mapping of its fields for a dataclass, a list for list[...],
    a single value otherwise. The values' own types are left to Drake's loader."""
    field = f"{name}: " if name else ""
    if dataclasses.is_dataclass(schema):
        if not isinstance(value, dict):
            raise InputError(f"{where}: {field}expected a mapping of {schema.__name__}'s "
                             f"fields, got {_kind(value)}")
        types = typing.get_type_hints(schema)
        for key, sub in value.items():
            path = f"{name}.{key}" if name else str(key)
            if key not in types:
                known = ", ".join(f.name for f in dataclasses.fields(schema))
                raise InputError(f"{where}: unknown key {path!r} (the keys of "
                                 f"{schema.__name__}: {known})")
            _check_shape(sub, types[key], where, path)
    elif typing.get_origin(schema) is list:
        if not isinstance(value, list):
            raise InputError(f"{where}: {field}expected a list, got {_kind(value)}")
        (item,) = typing.get_args(schema)
        for i, sub in enumerate(value):
            _check_shape(sub, item, where, f"{name}[{i}]")
    elif isinstance(value, (dict, list)):
        raise InputError(f"{where}: {field}expected a single value, got {_kind(value)}")


def dump_yaml(obj) -> str:
    """YAML text of a task or settings dataclass (reloadable with yaml_load_typed)."""
    from pydrake.common.yaml import yaml_dump_typed

    return yaml_dump_typed(obj)
