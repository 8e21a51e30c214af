"""A config file that ``extends`` another and sets a nested dict of overrides: how an in-process override (a
campaign case) reaches processes that read only ``--config PATH`` (the multi-process PX4 trial)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any


def toml_value(value: Any, key: str = "") -> str:
    """One TOML value (inline tables for dicts). Raises ValueError naming ``key`` for what TOML cannot hold."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{key}: {value} cannot be written to a config file")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)   # a JSON string is a TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v, f"{key}[{i}]") for i, v in enumerate(value)) + "]"
    if isinstance(value, dict):
        items = (f"{json.dumps(str(k))} = {toml_value(v, f'{key}.{k}' if key else str(k))}" for k, v in value.items())
        return "{ " + ", ".join(items) + " }"
    raise ValueError(f"{key}: a {type(value).__name__} cannot be written to a config file")


def write_overlay_config(path: Path, base: Path, overrides: dict[str, Any], comment: str = "") -> Path:
    """Write ``path``: ``extends = base`` (absolute) plus one top-level key per entry of ``overrides``. Loading it
    gives what loading ``base`` with ``overrides`` gives (the loader merges an extends chain like overrides)."""
    lines = [f"# {comment}"] if comment else []
    lines.append(f"extends = {json.dumps(str(Path(base).resolve()))}")
    lines += [f"{json.dumps(str(k))} = {toml_value(v, str(k))}" for k, v in overrides.items()]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


__all__ = ["toml_value", "write_overlay_config"]
