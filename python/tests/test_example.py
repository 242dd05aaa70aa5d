"""The example notebook (script form) and the README's examples run as written."""

import re
import runpy

import pytest

for _needed in ("pandas", "matplotlib", "distributed"):  # `pip install "./python[test]"`
    pytest.importorskip(_needed)

from conftest import ROOT


def test_the_example_notebook_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("FORMATION_OUT", str(tmp_path))
    runpy.run_path(str(ROOT / "python/examples/quickstart.py"), run_name="quickstart")
    figure = tmp_path / "quickstart-trajectories.png"
    assert figure.stat().st_size > 10_000
    out = capsys.readouterr().out
    assert "result: every toolkit claim proved or held" in out
    assert "the cluster's table is the local one" in out


def python_blocks(markdown: str) -> list:
    return re.findall(r"```python\n(.*?)```", markdown, flags=re.S)


@pytest.mark.parametrize("document", ["README.md", "docs/python.md"])
def test_the_documented_examples_run_as_written(document, monkeypatch, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    blocks = python_blocks((ROOT / document).read_text())
    # From the first example that imports the package on: those before it read
    # files the program writes (the README's pandas examples).
    first = next(k for k, b in enumerate(blocks) if "import formation" in b)
    blocks = blocks[first:]
    assert blocks, f"{document} has Python examples"
    # One namespace per document: its examples build on each other, in order.
    namespace: dict = {}
    for block in blocks:
        if "SLURMCluster" in block:
            continue  # needs a Slurm cluster: documented, not run here
        exec(compile(block, f"{document} example", "exec"), namespace)
