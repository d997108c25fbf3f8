"""The README's learning example runs as printed."""
from pathlib import Path

import numpy as np


def test_readme_learning_example_runs():
    text = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    block = text.split("## Learning API in short", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)
    assert namespace["updated"].shape == (2, 14)
    # only the explored force dimension moved
    assert np.array_equal(namespace["updated"][0], namespace["dmp"].weights[0])
    assert not np.array_equal(namespace["updated"][1], namespace["dmp"].weights[1])
