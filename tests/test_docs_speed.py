"""docs/speed.md: its python snippet runs as written and prints exactly the block that follows it."""
import contextlib
import io
import re
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]


def test_speed_snippet_prints_what_the_page_shows():
    page = (ROOT / "docs" / "speed.md").read_text()
    m = re.search(r"```python\n(.*?)```\n\nprints\n\n```\n(.*?)```", page, flags=re.S)
    assert m, "docs/speed.md: expected a python block followed by 'prints' and its output block"
    code, shown = m.group(1), m.group(2)
    out, threads = io.StringIO(), torch.get_num_threads()
    try:
        with contextlib.redirect_stdout(out):
            exec(compile(code, "docs/speed.md", "exec"), {"__name__": "docs_speed_snippet"})
    finally:
        torch.set_num_threads(threads)   # the snippet sets one thread
    assert out.getvalue() == shown, f"docs/speed.md: the page shows\n{shown}\nthe snippet prints\n{out.getvalue()}"
