"""The README's Python example runs as written."""

import re
from pathlib import Path


def test_readme_python_example_runs():
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert text.lstrip().startswith("# tiltcopter")
    first = re.search(r"```bash\n(.*?)```", text, re.S).group(1).splitlines()
    assert first[0].startswith("python -m pip install -e .") and "python -m tiltcopter" in first[0]
    assert "pytest" in first[1]
    code = re.findall(r"```python\n(.*?)```", text, re.S)
    assert code
    namespace: dict = {}
    exec(compile(code[0], "README.md", "exec"), namespace)
    assert namespace["t"].feasible
    assert len(namespace["records"]) == 6


def test_readme_obstacle_example_runs():
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    code = re.findall(r"```python\n(.*?)```", text, re.S)
    namespace: dict = {}
    setup = "import numpy as np\nimport tiltcopter as tc\nv = tc.Vehicle.from_preset('double-tilt')\n"
    exec(compile(setup + code[1], "README.md", "exec"), namespace)
    assert namespace["out"].passed[0] and namespace["out"].summary(0)["contact"] is None
    assert len(namespace["sc"].obstacles) == 1
