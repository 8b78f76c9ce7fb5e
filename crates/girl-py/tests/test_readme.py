"""The README's Python section and examples/python run as written."""

from __future__ import annotations

import re
import runpy

import numpy as np

from conftest import ROOT


def test_the_readme_python_example_runs_and_recovers_the_weights(capsys):
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## From Python", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    scope: dict = {}
    exec(compile(code, "README.md (From Python)", "exec"), scope)
    out = capsys.readouterr().out
    assert "weights:" in out and "Theorem 2 bound" in out
    assert np.abs(scope["result"].weights - [0.3, 0.7]).max() < 0.05
    # The README shows the example script's code.
    script = (ROOT / "examples/python/fit_lqr.py").read_text()
    assert code.split("import girl\n", 1)[1].strip() in script


def test_the_example_script_runs():
    runpy.run_path(str(ROOT / "examples/python/fit_lqr.py"), run_name="__main__")


def test_the_readme_cluster_example_runs_as_written(capsys):
    section = (ROOT / "README.md").read_text().split("## From Python", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) == 2, "the Python section has the fit and the cluster examples"
    scope: dict = {}
    exec(compile("import girl\n" + blocks[1], "README.md (girl.cluster)", "exec"), scope)
    groups = scope["groups"]
    assert groups.labels.tolist() == [0, 1, 0, 1]
    assert np.abs(groups.weights - [[0.2, 0.8], [0.8, 0.2]]).max() < 0.1
    assert "[0 1 0 1]" in capsys.readouterr().out
