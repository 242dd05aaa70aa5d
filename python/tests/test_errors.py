"""Errors: a file that does not compile raises FormationError with the program's
diagnostic and positions; bad arguments raise ValueError naming them; a numerical
failure raises NumericalFailure; nothing panics."""

import json
from pathlib import Path

import pytest

import formation

pytest.importorskip("pandas")  # sweeps and claim tables are DataFrames: `pip install "./python[test]"`
from conftest import ROOT, run_cli

ERRORS = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "tests/inputs/errors").glob("*.formation"))


@pytest.mark.parametrize("path", ERRORS)
def test_language_errors_are_the_programs_diagnostics(cli, path):
    with pytest.raises(formation.FormationError) as raised:
        formation.load(path)
    e = raised.value
    # The positions are those of `--message-format json`, one object per error.
    p = run_cli(cli, "--message-format", "json", "check", path, check=False)
    assert p.returncode == 2
    objects = [json.loads(line) for line in p.stderr.splitlines() if line.startswith("{")]
    assert e.errors == objects
    first = objects[0]
    assert (e.line, e.column, e.end_line, e.end_column) == (
        first["line"], first["column"], first["end_line"], first["end_column"]
    )
    assert (e.code, e.message, e.help, e.file) == (first["code"], first["message"], first["help"], path)
    assert e.code.startswith("formation::") and e.line >= 1 and e.column >= 1
    # str() is the diagnostic the program prints (without colour: not a terminal).
    plain = run_cli(cli, "check", path, check=False)
    assert str(e) == plain.stderr.rstrip()
    assert f"{path}:{e.line}:{e.column}" in str(e)


def test_loads_names_the_text_in_its_diagnostics():
    with pytest.raises(formation.FormationError) as raised:
        formation.loads("formation x { }", name="inline.formation")
    e = raised.value
    assert (e.line, e.column, e.code) == (1, 11, "formation::syntax")
    assert "inline.formation:1:11" in str(e) and e.file == "inline.formation"
    assert isinstance(e, Exception) and not isinstance(e, ValueError)


def test_several_errors_are_all_reported():
    text = (ROOT / "examples/fig4.formation").read_text()
    broken = text.replace("k1 = ", "k1 = undefined_a + ", 1).replace("k2 = ", "k2 = undefined_b + ", 1)
    with pytest.raises(formation.FormationError) as raised:
        formation.loads(broken, name="two.formation")
    e = raised.value
    # Both undefined names, each with its own diagnostic, then the count the program prints.
    assert len(e.errors) == 2
    assert [err["code"] for err in e.errors] == ["formation::unknown_name"] * 2
    assert "undefined_a" in e.errors[0]["message"] + str(e) and "undefined_b" in str(e)
    assert str(e).endswith("2 errors")
    assert (e.line, e.column) == (e.errors[0]["line"], e.errors[0]["column"])


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(FileNotFoundError) as raised:
        formation.load(tmp_path / "nope.formation")
    assert "nope.formation" in str(raised.value)
    bad = tmp_path / "latin1.formation"
    bad.write_bytes(b'formation "x" {\n  # caf\xe9\n}\n')
    with pytest.raises(formation.FormationError) as raised:
        formation.load(bad)
    assert (raised.value.line, raised.value.column) == (2, 8)  # the byte after `  # caf`
    assert "not valid UTF-8" in str(raised.value)


@pytest.fixture(scope="module")
def fig4():
    return formation.load(ROOT / "examples/fig4.formation")


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"k1": 0.0}, ["k1=0", "k1 must be"]),
        ({"kappa1": 2.0}, ["kappa1=2"]),
        ({"wobble": 1.0}, ["cannot set `wobble`", "k1", "delay"]),
        ({"delay": 0.01}, ["`delay` needs `sample_period`"]),
    ],
)
def test_invalid_settings_are_value_errors_naming_them(fig4, kwargs, words):
    with pytest.raises(ValueError) as raised:
        fig4.with_settings(**kwargs)
    for w in words:
        assert w in str(raised.value)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"t_end": -1.0}, ["t_end must be positive"]),
        ({"rtol": 1.0}, ["rtol must be in [1e-14, 1)"]),
        ({"output_step": 1e-9}, ["output_step", "cap"]),
        ({"method": "rk4"}, ["method must be `auto`, `explicit` or `implicit`"]),
        ({"layout": "tall"}, ["layout must be 'long' or 'wide'"]),
    ],
)
def test_invalid_simulation_arguments(fig4, kwargs, words):
    with pytest.raises(ValueError) as raised:
        fig4.simulate(**kwargs)
    for w in words:
        assert w in str(raised.value)
    assert "--" not in str(raised.value), "the message names the Python argument, not the flag"


def test_invalid_verify_arguments(fig4):
    with pytest.raises(ValueError, match="unknown claim `nope`; valid ids: assumption1.regular"):
        fig4.verify(only=["nope"])
    with pytest.raises(ValueError, match="samples .* is above the cap"):
        fig4.verify(samples=10**12)


def test_invalid_sweeps_fail_before_any_run(fig4):
    with pytest.raises(ValueError, match="cannot set `wobble`"):
        formation.sweep(fig4, {"wobble": [1.0]})
    with pytest.raises(ValueError, match="k1=0"):
        formation.sweep(fig4, {"k1": [1.0, 0.0]})
    with pytest.raises(ValueError, match="expected start:stop:step"):
        formation.sweep(fig4, {"k1": "1:2"})
    with pytest.raises(ValueError, match="the grid is empty"):
        formation.sweep(fig4, {})


@pytest.mark.parametrize(
    "path, words",
    [
        ("tests/inputs/numerical/singular-path.formation", ["numerical failure", "robot `r1`", "at t = "]),
        ("tests/inputs/numerical/blow-up.formation", ["numerical failure", "at t = 0.21"]),
    ],
)
def test_numerical_failures_raise_numerical_failure(cli, path, words):
    f = formation.load(path)
    with pytest.raises(formation.NumericalFailure) as raised:
        f.simulate()
    for w in words:
        assert w in str(raised.value)
    p = run_cli(cli, "simulate", path, "--out", "/dev/null", check=False)
    assert p.returncode == 3 and str(raised.value) in p.stderr
    # In a sweep a numerical failure is a row, not an exception.
    table = formation.sweep(f, {"k1": [1.0]})
    assert table["reason"].tolist() == ["numerical_failure"] and not table["converged"][0]
    assert isinstance(table["failure"][0], str) and table["failure"][0]


def test_warnings_are_issued_on_load(root):
    for path in sorted((root / "tests/inputs/warnings").glob("*.formation")):
        with pytest.warns(formation.FormationWarning):
            f = formation.load(path)
        assert f.warnings and all("warning" in w.lower() or "⚠" in w for w in f.warnings)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"samples": 0}, "samples must be a positive integer, got 0"),
        ({"samples": -5}, "samples must be a positive integer, got -5"),
        ({"samples": 2.5}, "samples must be a positive integer, got 2.5"),
        ({"samples": True}, "samples must be a positive integer, got True"),
        ({"seed": -1}, "seed must be an integer from 0 to 2^64 - 1, got -1"),
        ({"seed": 2**64}, "seed must be an integer from 0 to 2^64 - 1"),
    ],
)
def test_verify_counts_are_checked_as_the_program_checks_them(fig4, kwargs, words):
    with pytest.raises(ValueError) as raised:
        fig4.verify(**kwargs)
    assert words in str(raised.value)
    with pytest.raises(ValueError):
        formation.verify_many([fig4], **kwargs)


def test_only_takes_a_comma_separated_string_as_the_flag_does(fig4):
    a = fig4.verify(only="assumption1.regular,eq21.gain_condition")
    b = fig4.verify(only=["assumption1.regular", "eq21.gain_condition"])
    assert a.claims["id"].tolist() == b.claims["id"].tolist() == ["assumption1.regular", "eq21.gain_condition"]


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"converged_below": 0.0}, "converged_below must be positive and finite"),
        ({"converged_below": float("nan")}, "converged_below must be positive and finite"),
        ({"threads": 0}, "threads must be a positive integer"),
        ({"chunk_size": 0, "client": object()}, "chunk_size must be a positive integer"),
        ({"min_task_seconds": -1.0}, "min_task_seconds must be positive and finite"),
    ],
)
def test_sweep_arguments_are_checked_before_any_run(fig4, kwargs, words):
    with pytest.raises(ValueError) as raised:
        formation.sweep(fig4, {"k1": [1.0]}, **kwargs)
    assert words in str(raised.value)


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -1.0])
def test_settings_that_are_not_numbers_in_range_are_refused(fig4, value):
    with pytest.raises(ValueError) as raised:
        fig4.with_settings(k2=value)
    assert "k2=" in str(raised.value)


def test_a_setting_given_twice_in_a_grid_is_refused(fig4):
    with pytest.raises(ValueError):
        formation.sweep(fig4, [("k1", [1.0]), ("k1", [2.0])])
    with pytest.raises(ValueError, match="`k1` has no values"):
        formation.sweep(fig4, {"k1": []})


def test_verify_margins_must_be_a_bool():
    f = formation.load("tests/verify/line-sampled.formation")
    with pytest.raises(TypeError, match="margins must be True or False, got 1"):
        f.verify(only="cert.sampled", margins=1)
    report = f.verify(only="cert.sampled", margins=True)
    margin = report.data["claims"][0]["evidence"]["max_delay"]
    assert margin["proved_on"][0] == 0.0 and margin["value"] > 0.0


@pytest.mark.parametrize(
    "path, words",
    [
        ("examples/fig4-tuned-safe.formation", ["method = implicit with the safety filter", "use auto or explicit"]),
        ("examples/etsro-limits.formation", ["method = implicit with actuator limits or sampled-data control"]),
    ],
)
def test_implicit_is_refused_where_the_loop_has_no_newton_solver(path, words):
    with pytest.raises(ValueError) as raised:
        formation.load(ROOT / path).simulate(t_end=1.0, method="implicit")
    for w in words:
        assert w in str(raised.value)


def test_implicit_runs_a_dynamic_file_and_reports_its_newton_work():
    df = formation.load(ROOT / "examples/etsro-experiment1.formation").simulate(t_end=5.0, method="implicit")
    summary = df.attrs["summary"]
    assert summary["method"] == "implicit"
    assert summary["newton"]["jacobians"] > 0
    assert summary["newton"]["factorisations"] >= summary["newton"]["jacobians"]
    assert "Newton: " in df.attrs["summary_text"]
