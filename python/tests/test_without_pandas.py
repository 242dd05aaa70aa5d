"""Without pandas: `to_numpy=True` gives the trajectory as numpy arrays, and what needs
a DataFrame says how to get one."""

import sys

import numpy as np
import pytest

import formation


@pytest.fixture
def no_pandas(monkeypatch):
    # `import pandas` raises ImportError while this is set.
    monkeypatch.setitem(sys.modules, "pandas", None)


def test_arrays_need_no_pandas(no_pandas):
    f = formation.load("examples/fig4.formation")
    arrays = f.simulate(t_end=2.0, to_numpy=True)
    assert isinstance(arrays["t"], np.ndarray) and arrays["t"].dtype == np.float64
    assert arrays["t"][0] == 0.0 and arrays["t"][-1] == 2.0
    assert len(arrays["robot"]) == len(arrays["t"]) == 3 * 201
    assert list(arrays["robot"][:3]) == f.robots
    assert arrays.units["ye"] == "m" and arrays.summary["t_end"] == 2.0
    assert "final errors at t = 2" in arrays.summary_text
    wide = f.simulate(t_end=2.0, layout="wide", to_numpy=True)
    assert "r1.ye" in wide and len(wide["t"]) == 201
    # The report's own fields need no pandas either.
    report = f.verify(only="assumption1.regular")
    assert report.passed and report.claim("assumption1.regular")["status"] == "proved"


def test_a_dataframe_without_pandas_says_how_to_get_one(no_pandas):
    f = formation.load("examples/fig4.formation")
    with pytest.raises(ImportError, match=r"pip install pandas.*to_numpy=True"):
        f.simulate(t_end=1.0)
    with pytest.raises(ImportError, match="pip install pandas"):
        f.verify(only="assumption1.regular").claims
