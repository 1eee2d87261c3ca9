"""The README's examples run: every ```python block right after a ``<!-- test -->`` line.

The blocks run in order, sharing one namespace (a later block may use an earlier block's
names), in a fresh folder that holds ``runs/demo/best.pt``, a tiny trained model, at the path
``make demo`` writes to.
"""

from __future__ import annotations

import shutil
import traceback
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
MARKER = "<!-- test -->"


def marked_blocks(text: str) -> list[tuple[int, str]]:
    """``(line number, code)`` of each ```python block whose fence follows a marker line
    (blank lines between are allowed). A marker before anything else is an error."""
    lines = text.splitlines()
    blocks = []
    for index, line in enumerate(lines):
        if line.strip() != MARKER:
            continue
        start = index + 1
        while start < len(lines) and not lines[start].strip():
            start += 1
        if start == len(lines) or lines[start].strip() != "```python":
            raise ValueError(f"README line {index + 1}: {MARKER} is not followed by a ```python block")
        end = start + 1
        while end < len(lines) and lines[end].strip() != "```":
            end += 1
        if end == len(lines):
            raise ValueError(f"README line {start + 1}: the ```python block is never closed")
        blocks.append((start + 2, "\n".join(lines[start + 1:end])))
    return blocks


def test_marked_blocks_are_found():
    text = "\n".join(["# Title", "```python", "skipped = 1", "```", MARKER, "", "```python",
                      "x = 1", "```", "text", MARKER, "```python", "y = x + 1", "```"])
    assert marked_blocks(text) == [(8, "x = 1"), (13, "y = x + 1")]
    with pytest.raises(ValueError, match="not followed by"):
        marked_blocks(f"{MARKER}\n```bash\nls\n```")


def test_the_readme_examples_run(tiny_checkpoint, tmp_path, monkeypatch):
    blocks = marked_blocks(README.read_text()) if README.is_file() else []
    if not blocks:
        pytest.skip(f"README.md has no ```python block marked {MARKER} yet")
    (tmp_path / "runs" / "demo").mkdir(parents=True)
    shutil.copy(tiny_checkpoint, tmp_path / "runs" / "demo" / "best.pt")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__readme__"}
    for line, code in blocks:
        try:
            exec(compile(code, f"README.md (block at line {line})", "exec"), namespace)
        except Exception:
            pytest.fail(f"the README example at line {line} failed:\n{traceback.format_exc()}")
