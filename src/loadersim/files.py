"""Writing files: atomically (a reader, or a resumed sweep, never sees half a file), and TOML."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path


def write_atomic(path: str | Path, text: str | bytes) -> Path:
    """Writes `text` (or bytes) to a temporary file beside `path`, then renames it over `path`."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(text) if isinstance(text, bytes) else tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)
    return path


def dump_toml(table: dict, prefix: str = "") -> str:
    """A table of numbers, strings, booleans, lists and sub-tables as TOML text (what the machine
    table and a scenario hold): strings in UTF-8 with JSON's escapes (TOML's), inf and nan as
    TOML spells them, keys quoted where they are not bare."""
    lines, tables = [], []
    for key, value in table.items():
        if isinstance(value, dict):
            tables.append((key, value))
        else:
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for key, value in tables:
        name = f"{prefix}.{_toml_key(key)}" if prefix else _toml_key(key)
        lines.append(f"\n[{name}]")
        lines.append(dump_toml(value, name))
    return "\n".join(lines)


def _toml_key(key: str) -> str:
    return key if key and all(c.isascii() and (c.isalnum() or c in "_-") for c in key) \
        else json.dumps(key, ensure_ascii=False)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        # JSON's escapes are TOML's basic-string escapes; TOML also wants DEL escaped
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007F")
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML for {type(value).__name__} {value!r}")
