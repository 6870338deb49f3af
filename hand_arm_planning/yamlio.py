"""Reading a YAML file whose top level must be a mapping, with errors that name the file."""
from __future__ import annotations

from pathlib import Path

import yaml


def read_yaml_mapping(path, what: str) -> dict:
    """The top-level mapping of a YAML file; ValueError '<what> <path>: ...' otherwise."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ValueError(f"{what} {path}: cannot be read: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"{what} {path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{what} {path}: expected a mapping at the top level")
    return data
