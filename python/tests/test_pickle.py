"""A Formation pickles as its source text, name and changed settings (what Dask
sends to a worker), and is compiled again where it is unpickled."""

import pickle

import numpy as np

import pytest

import formation

pytest.importorskip("pandas")  # sweeps and claim tables are DataFrames: `pip install "./python[test]"`
from conftest import ROOT


def test_a_pickled_formation_is_the_same_formation():
    f = formation.load("examples/etsro-sampled.formation").with_settings(delay=0.002, k1=1.5)
    data = pickle.dumps(f)
    # Its text and name travel, not the compiled program.
    assert f.source.encode("utf-8") in data and len(data) < len(f.source.encode("utf-8")) + 500
    g = pickle.loads(data)
    assert (g.name, g.source, g.settings) == (f.name, f.source, f.settings)
    assert g.settings == [("delay", 0.002), ("k1", 1.5)]
    a, b = f.simulate(t_end=2.0), g.simulate(t_end=2.0)
    for c in a.columns:
        if c != "robot":
            assert np.array_equal(a[c].to_numpy(), b[c].to_numpy()), c
    claims = [f.verify(only=["eq21.gain_condition"]).claims, g.verify(only=["eq21.gain_condition"]).claims]
    assert claims[0].equals(claims[1])


def test_settings_compose_and_the_original_is_unchanged():
    f = formation.load(ROOT / "examples/fig4.formation")
    g = f.with_settings(k1=2.0).with_settings(k2=0.5, t_end=5.0)
    assert f.settings == [] and f.simulation["t_end"] == 30.0
    assert g.settings == [("k1", 2.0), ("k2", 0.5), ("t_end", 5.0)]
    assert g.simulation["t_end"] == 5.0
    h = pickle.loads(pickle.dumps(g))
    assert h.simulation == g.simulation and repr(h) == repr(g)
    assert "settings=[k1=2, k2=0.5, t_end=5]" in repr(g)


def test_loads_round_trips_through_pickle():
    text = (ROOT / "examples/fig5.formation").read_text()
    f = formation.loads(text, name="fig5-copy.formation")
    g = pickle.loads(pickle.dumps(f, protocol=pickle.HIGHEST_PROTOCOL))
    assert g.name == "fig5-copy.formation" and g.robots == f.robots
    assert g.verify(only=["assumption1.regular"]).data["file"] == "fig5-copy.formation"
