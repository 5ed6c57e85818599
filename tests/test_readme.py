"""The README's Python examples run as written (each block after the ones before it)."""

import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def test_the_readme_python_examples_run():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    assert len(blocks) >= 3
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, str(README), "exec"), namespace)  # our own README
    # The fast path and the exact filter agree on the example's reading.
    assert abs(namespace["fast"].p_present - namespace["exact"].p_present) < 1e-12
