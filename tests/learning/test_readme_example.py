"""The README's usage examples must keep running."""
import re
from pathlib import Path

README = Path(__file__).resolve().parents[2] / "appliance" / "learning" / "README.md"


def test_fit_and_pi2_examples_run():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)
    namespace: dict = {}
    exec(blocks[0], namespace)
    exec(blocks[1], namespace)
    assert namespace["dmp"].scaling == ("goal", "unit", "amplitude", "amplitude")
    assert namespace["noiseless"].kind == "evaluation"
    assert namespace["pi2"].update_index == 1
