"""The package against the `formation` program on every example: the same JSON
report byte for byte (apart from the keys named `elapsed_ms`), the same readable
report, the same trajectories value for value, the same tuning."""

import csv
import io
import json
import re

import numpy as np
import pytest

pd = pytest.importorskip("pandas")  # `pip install "./python[test]"`

import formation
from conftest import EXAMPLES, run_cli

ELAPSED = re.compile(r'"elapsed_ms": [0-9.eE+-]+')


def without_elapsed(text: str) -> str:
    return ELAPSED.sub('"elapsed_ms": _', text)


@pytest.mark.parametrize("path", EXAMPLES)
def test_verify_report_is_the_programs(cli, path):
    f = formation.load(path)
    report = f.verify()
    json_cli = run_cli(cli, "verify", path, "--json")
    human_cli = run_cli(cli, "verify", path)
    assert without_elapsed(report.json + "\n") == without_elapsed(json_cli.stdout)
    assert ELAPSED.search(report.json), "the report carries its timings"
    assert str(report) == human_cli.stdout
    assert report.exit_status == json_cli.returncode
    assert report.passed == (json_cli.returncode == 0)
    doc = json.loads(json_cli.stdout)
    claims = report.claims
    assert list(claims["id"]) == [c["id"] for c in doc["claims"]]
    assert list(claims["status"]) == [c["status"] for c in doc["claims"]]
    assert list(claims["depends_on"]) == [c["depends_on"] for c in doc["claims"]]
    assert list(claims.columns[:5]) == ["id", "status", "origin", "summary", "depends_on"]


def test_verify_options_are_the_programs(cli):
    path = "examples/fig4.formation"
    only = ["eq19.lyapunov", "assumption1.regular"]
    report = formation.load(path).verify(samples=200, seed=7, only=only)
    p = run_cli(cli, "verify", path, "--json", "--samples", "200", "--seed", "7", "--only", ",".join(only))
    assert without_elapsed(report.json + "\n") == without_elapsed(p.stdout)
    assert report.data["samples"] == 200 and report.data["seed"] == 7


def read_csv(text: str) -> pd.DataFrame:
    """The program's CSV, every number read by Python's correctly rounded `float`
    (the shortest round-trip decimals read back to the same doubles); a column with
    a word in it (`robot`, `reason`, `converged`) stays text."""
    rows = list(csv.reader(io.StringIO(text)))
    header, body = rows[0], rows[1:]
    columns = {}
    for k, name in enumerate(header):
        values = [r[k] for r in body]
        try:
            columns[name] = [float(v) if v != "" else float("nan") for v in values]
        except ValueError:
            columns[name] = values
    return pd.DataFrame(columns)


def is_text(column: pd.Series) -> bool:
    return not pd.api.types.is_numeric_dtype(column) or pd.api.types.is_bool_dtype(column)


def assert_same_frame(df: pd.DataFrame, expected: pd.DataFrame):
    assert list(df.columns) == list(expected.columns)
    assert len(df) == len(expected)
    for name in df.columns:
        if is_text(df[name]):
            assert [str(v) for v in df[name]] == list(expected[name]), name
        else:
            a, b = df[name].to_numpy(), expected[name].to_numpy(dtype=float)
            # Bit for bit, NaN where the CSV says NaN.
            assert np.array_equal(a, b, equal_nan=True), name


@pytest.mark.parametrize("path", EXAMPLES)
def test_long_trajectory_is_the_programs(cli, path):
    f = formation.load(path)
    df = f.simulate()
    p = run_cli(cli, "simulate", path, "--layout", "long")
    assert p.returncode == 0, p.stderr
    assert_same_frame(df, read_csv(p.stdout))
    # The run summary is the one the program prints on standard error.
    assert df.attrs["summary_text"] in p.stderr
    assert df.attrs["units"]["t"] == "s" and df.attrs["units"]["x"] == "m"
    assert df.attrs["units"]["robot"] == ""


@pytest.mark.parametrize("path", ["examples/fig4.formation", "examples/etsro-limits.formation"])
def test_wide_trajectory_and_overrides_are_the_programs(cli, path):
    f = formation.load(path)
    df = f.simulate(t_end=4.0, output_step=0.05, rtol=1e-9, layout="wide")
    p = run_cli(cli, "simulate", path, "--t-end", "4", "--output-step", "0.05", "--rtol", "1e-9")
    assert p.returncode == 0, p.stderr
    assert_same_frame(df, read_csv(p.stdout))
    assert df["t"].iloc[-1] == 4.0


def test_json_summary_is_the_programs(cli):
    path = "examples/etsro-limits.formation"
    df = formation.load(path).simulate()
    p = run_cli(cli, "simulate", path, "--format", "json")
    assert df.attrs["summary"] == json.loads(p.stdout)["summary"]
    assert df.attrs["summary"]["saturated_samples"] is not None


def test_arrays_without_pandas_hold_the_same_values():
    f = formation.load("examples/fig4.formation")
    df = f.simulate(t_end=3.0)
    arrays = f.simulate(t_end=3.0, to_numpy=True)
    assert isinstance(arrays, formation.Arrays)
    assert list(arrays) == list(df.columns)
    for name, values in arrays.items():
        assert isinstance(values, np.ndarray)
        if values.dtype == object:
            assert list(values) == list(df[name]), name
        else:
            assert np.array_equal(values, df[name].to_numpy()), name
    assert arrays.summary == df.attrs["summary"]
    assert arrays.units == df.attrs["units"]


def test_method_override_is_the_files_setting(cli, tmp_path):
    path = "examples/fig4.formation"
    text = open(path).read()
    assert "method" not in text.split("simulate", 1)[1].split("}", 1)[0]
    changed = text.replace("simulate {", "simulate {\n    method = implicit;", 1)
    edited = tmp_path / "implicit.formation"
    edited.write_text(changed)
    df = formation.load(path).simulate(t_end=2.0, method="implicit")
    p = run_cli(cli, "simulate", str(edited), "--t-end", "2", "--layout", "long")
    assert_same_frame(df, read_csv(p.stdout))
    assert df.attrs["summary"]["method"] == "implicit"


def test_tune_is_the_programs(cli, tmp_path):
    # One tune per side (a tune takes seconds): the JSON, the fragment and the
    # written file of the program against one Tuning.
    path = "examples/fig4.formation"
    f = formation.load(path)
    tuning = f.tune()
    assert tuning.data == json.loads(run_cli(cli, "tune", path, "--json").stdout)
    written = tmp_path / "tuned.formation"
    p = run_cli(cli, "tune", path, "--write", str(written))
    assert tuning.fragment == p.stdout
    assert tuning.feasible and tuning.alpha is not None and tuning.alpha > 0
    assert set(tuning.gains) == {"k1", "k2", "eps_omega"}
    # The tuned copy is the file the program writes.
    a, b = tuning.apply(f).simulate(t_end=5.0), formation.load(written).simulate(t_end=5.0)
    assert_same_frame(a, b)


def test_dynamic_tune_is_the_programs(cli):
    path = "examples/etsro-experiment1.formation"
    tuning = formation.load(path).tune()
    assert tuning.data == json.loads(run_cli(cli, "tune", path, "--json").stdout)
    assert tuning.data["controller"] == "dynamic" and tuning["K1"] == tuning.data["K1"]


def test_sweep_is_the_programs(cli):
    path = "examples/fig4.formation"
    table = formation.sweep(formation.load(path), {"k1": "0.5:1.5:0.5", "t_end": [5, 10]})
    p = run_cli(cli, "simulate", path, "--sweep", "k1=0.5:1.5:0.5", "--sweep", "t_end=5,10")
    expected = read_csv(p.stdout)
    shared = [c for c in expected.columns]
    assert [c for c in table.columns if c != "failure"] == shared
    for c in shared:
        if is_text(table[c]):
            # The CSV writes booleans as `true`/`false`.
            shown = [str(v).lower() if isinstance(v, (bool, np.bool_)) else str(v) for v in table[c]]
            assert shown == list(expected[c]), c
        else:
            assert np.array_equal(table[c].to_numpy(dtype=float), expected[c].to_numpy(dtype=float)), c
