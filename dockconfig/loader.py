"""Reading a scenario config file: the ``extends`` chain, overrides, and error messages that name file and key."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from pydantic import ValidationError


class ConfigFileError(ValueError):
    """A config file that cannot be used; the message names the file and the key."""


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` merged into ``base`` table by table (later wins); neither is modified."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def read_toml_tree(path: Path, error: type[ConfigFileError] = ConfigFileError,
                   _seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """Read ``path`` and the chain of files it ``extends``, merged (later files win); problems raise ``error``."""
    path = Path(path).resolve()
    if path in _seen:
        raise error(f"{path}: extends: cycle through {' -> '.join(str(p) for p in _seen)}")
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError as exc:
        raise error(f"{path}: file not found") from exc
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from exc
    parent = data.get("extends")
    if parent is None:
        return data
    if not isinstance(parent, str):
        raise error(f"{path}: extends: must be a file name")
    merged = merge(read_toml_tree(path.parent / parent, error, _seen + (path,)), data)
    merged.pop("extends", None)
    return merged


def read_config_data(path: Path, overrides: dict[str, Any] | None,
                     error: type[ConfigFileError] = ConfigFileError) -> dict[str, Any]:
    """The merged tables of ``path``'s ``extends`` chain with ``overrides`` (a nested dict) on top."""
    data = read_toml_tree(path, error)
    return merge(data, overrides) if overrides else data


def describe_validation_error(path: Path, exc: ValidationError) -> str:
    """One ``<file>: <dotted.key>: <message>`` line per problem pydantic found."""
    lines = []
    for err in exc.errors():
        key = ".".join(str(part) for part in err["loc"]) or "<top>"
        lines.append(f"{path}: {key}: {err['msg']}")
    return "\n".join(lines)
