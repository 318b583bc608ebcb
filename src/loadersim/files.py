"""Writing files: atomically (a reader, or a resumed sweep, never sees half a file), and TOML."""

from __future__ import annotations

import json
import os
from pathlib import Path


def write_atomic(path: str | Path, text: str | bytes) -> Path:
    """Writes `text` (or bytes) to a temporary file beside `path`, then renames it over `path`."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(text) if isinstance(text, bytes) else tmp.write_text(text)
    tmp.replace(path)
    return path


def dump_toml(table: dict, prefix: str = "") -> str:
    """A table of numbers, strings, lists and sub-tables as TOML text (what the machine table and
    a scenario hold; JSON's string and number syntax is TOML's)."""
    lines, tables = [], []
    for key, value in table.items():
        if isinstance(value, dict):
            tables.append((key, value))
        else:
            lines.append(f"{json.dumps(key) if '.' in key else key} = {json.dumps(value)}")
    for key, value in tables:
        name = f"{prefix}.{key}" if prefix else key
        lines.append(f"\n[{name}]")
        lines.append(dump_toml(value, name))
    return "\n".join(lines)
