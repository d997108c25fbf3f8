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



def test_readme_layout_table_lists_every_package_folder():
    repo = Path(__file__).resolve().parents[2]
    section = (repo / "README.md").read_text().split("## Layout", 1)[1].split("\n## ", 1)[0]
    rows = {line.split("`")[1].rstrip("/") for line in section.splitlines() if line.startswith("| `")}
    tree = {str(path.parent.relative_to(repo)) for path in repo.glob("*/**/*.py")
            if path.relative_to(repo).parts[0] not in {".venv", "build", "tests"} and "__pycache__" not in path.parts}
    tree |= {"tests", "sim/models"}  # the tests are one row; the models are MJCF files
    assert rows == tree, f"only in the README: {sorted(rows - tree)}; only in the tree: {sorted(tree - rows)}"
