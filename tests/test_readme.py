"""The README's Python examples run as written (in a temporary folder), and `examples/` holds
each as a script, word for word."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
EXAMPLES = {"## Python API": "api.py", "## Reinforcement learning": "gym_env.py"}


def _block(heading: str) -> str:
    text = README.read_text()
    return re.search(r"```python\n(.*?)```", text[text.index(heading):], re.S).group(1)


@pytest.mark.slow
def test_the_python_api_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(_block("## Python API"), "README.md", "exec"), {})  # noqa: S102 - our own documentation
    assert (tmp_path / "runs" / "api-demo" / "manifest.json").is_file()


def test_the_gymnasium_example_runs():
    pytest.importorskip("gymnasium")
    exec(compile(_block("## Reinforcement learning"), "README.md", "exec"), {})  # noqa: S102 - our own documentation


@pytest.mark.parametrize("heading", EXAMPLES)
def test_each_example_script_is_the_readmes_block(heading):
    script = (ROOT / "examples" / EXAMPLES[heading]).read_text()
    assert script.endswith(_block(heading))  # a docstring, then the README's code as it is
