"""`Formation`, `Report` and `Tuning`: the Python face of the Rust extension."""

from __future__ import annotations

import json
import os
import warnings
from typing import TYPE_CHECKING, Any, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _formation

if TYPE_CHECKING:  # pragma: no cover
    import pandas


class FormationWarning(UserWarning):
    """A warning of the language about a file (e.g. a violated gain condition (21))."""


def _pandas() -> Any:
    try:
        import pandas
    except ImportError as e:  # pragma: no cover - exercised only without pandas
        raise ImportError(
            "this needs pandas (pip install pandas); pass to_numpy=True for numpy arrays"
        ) from e
    return pandas


class Arrays(Dict[str, np.ndarray]):
    """A trajectory as a dict of numpy arrays, column name to values (the robot
    column holds strings), with the run summary and the units beside it."""

    summary: Dict[str, Any]
    """The run summary: the ``summary`` of ``simulate --format json``."""
    units: Dict[str, str]
    """Column name to its SI unit (``1``: dimensionless, ``mixed``: see the docs)."""
    summary_text: str
    """The summary as the program prints it on standard error."""


class Formation:
    """A compiled ``.formation`` file: its validated scenario, and what can be done
    with it. Make one with :func:`load` or :func:`loads`; :meth:`with_settings`
    makes modified copies. A ``Formation`` pickles as its source text, name and
    changed settings, and is compiled again where it is unpickled (a Dask worker)."""

    __slots__ = ("_core",)

    def __init__(self, core: _formation.Formation) -> None:
        self._core = core

    # -- what it is ---------------------------------------------------------------
    @property
    def name(self) -> str:
        """The file name given to :func:`load` (or the ``name`` given to :func:`loads`)."""
        return self._core.name

    @property
    def source(self) -> str:
        """The file's text."""
        return self._core.source

    @property
    def formation_name(self) -> str:
        """The name in ``formation NAME { ... }``."""
        return self._core.formation_name

    @property
    def robots(self) -> List[str]:
        """The robots' names, in file order."""
        return self._core.robots

    @property
    def dynamic(self) -> bool:
        """Does the file model the robots' dynamics?"""
        return self._core.dynamic

    @property
    def settings(self) -> List[Tuple[str, float]]:
        """The settings changed by :meth:`with_settings`, in order."""
        return self._core.settings

    @property
    def simulation(self) -> Dict[str, Any]:
        """The simulation settings in force (``t_end, output_step, rtol, atol, method``)."""
        return self._core.simulation

    @property
    def warnings(self) -> List[str]:
        """The file's warnings, rendered as the program prints them."""
        return self._core.warnings

    def __repr__(self) -> str:
        return repr(self._core)

    def __reduce__(self) -> Tuple[Any, Tuple[str, str, List[Tuple[str, float]]]]:
        return (_restore, (self.source, self.name, self.settings))

    # -- modified copies ------------------------------------------------------------
    def with_settings(self, **settings: float) -> "Formation":
        """A copy with settings changed, e.g. ``f.with_settings(k1=2.0, delay=0.01)``.

        The names are those ``formation simulate --sweep`` varies (``formation.SETTINGS``):
        per-robot gains and limits apply to every robot. The copy is validated again;
        an invalid value raises ``ValueError`` naming it."""
        changes = [(name, float(value)) for name, value in settings.items()]
        return Formation(self._core.with_settings(changes))

    # -- simulate -------------------------------------------------------------------
    def simulate(
        self,
        t_end: Optional[float] = None,
        output_step: Optional[float] = None,
        rtol: Optional[float] = None,
        atol: Optional[float] = None,
        method: Optional[str] = None,
        layout: str = "long",
        to_numpy: bool = False,
    ) -> Union["pandas.DataFrame", Arrays]:
        """Simulates the closed loop, as ``formation simulate`` does.

        Returns a ``pandas.DataFrame`` in the program's CSV layout: ``layout="long"``
        (one row per time and robot, with a ``robot`` column) or ``"wide"`` (one row per
        time, ``NAME.x`` per robot); the same column names and values as the CSV.
        ``df.attrs`` holds ``units`` (column → SI unit), ``summary`` (the run summary of
        ``simulate --format json``), ``summary_text`` and ``formation``. With
        ``to_numpy=True`` the columns come as an :class:`Arrays` dict instead (no
        pandas needed). The keyword arguments override the file's ``simulate { ... }``.
        A Ctrl-C stops the run (``KeyboardInterrupt``)."""
        if layout not in ("long", "wide"):
            raise ValueError(f"layout must be 'long' or 'wide', not {layout!r}")
        out = self._core.simulate(t_end, output_step, rtol, atol, method, layout == "long")
        columns: Dict[str, np.ndarray] = {}
        for name, column in zip(out["names"], out["columns"]):
            if isinstance(column, bytes):
                columns[name] = np.frombuffer(column, dtype="<f8").copy()
            else:
                columns[name] = np.array(column, dtype=object)
        units = dict(zip(out["names"], out["units"]))
        summary = json.loads(out["summary"])
        if to_numpy:
            arrays = Arrays(columns)
            arrays.summary = summary
            arrays.units = units
            arrays.summary_text = out["summary_text"]
            return arrays
        pd = _pandas()
        df = pd.DataFrame(columns, copy=False)
        df.attrs["formation"] = self.formation_name
        df.attrs["units"] = units
        df.attrs["summary"] = summary
        df.attrs["summary_text"] = out["summary_text"]
        df.attrs["layout"] = layout
        return df

    # -- verify and tune ----------------------------------------------------------------
    def verify(
        self,
        samples: Optional[int] = None,
        seed: Optional[int] = None,
        only: Union[None, str, Sequence[str]] = None,
        margins: bool = False,
    ) -> "Report":
        """Checks every claim of the theory on this formation, as ``formation verify``
        does (``samples``, ``seed``, ``only`` and ``margins`` as its options; ``margins``
        computes the delay and period margins of ``cert.sampled``). A refuted claim is
        a result (``report.passed`` is false), not an exception."""
        if not isinstance(margins, bool):
            raise TypeError(f"margins must be True or False, got {margins!r}")
        out = self._core.verify(*_verify_arguments(samples, seed, only), margins)
        return Report(out)

    def tune(self) -> "Tuning":
        """Chooses the gains with certificates G and U (S on a sampled file), as ``formation tune`` does."""
        return Tuning(self._core.tune())


def _verify_arguments(
    samples: Optional[int], seed: Optional[int], only: Union[None, str, Sequence[str]]
) -> Tuple[Optional[int], Optional[int], Optional[List[str]]]:
    """``verify``'s options checked as the program checks ``--samples``, ``--seed`` and
    ``--only`` (a string is a comma-separated list of ids, as ``--only`` takes)."""
    if samples is not None and (not _is_int(samples) or samples < 1):
        raise ValueError(f"samples must be a positive integer, got {samples!r}")
    if seed is not None and (not _is_int(seed) or not 0 <= seed < 2**64):
        raise ValueError(f"seed must be an integer from 0 to 2^64 - 1, got {seed!r}")
    if isinstance(only, str):
        only = [i.strip() for i in only.split(",")]
    return samples, seed, None if only is None else [str(i) for i in only]


def _is_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _restore(source: str, name: str, settings: List[Tuple[str, float]]) -> Formation:
    """Unpickles a :class:`Formation`: compiles its text again, re-applies its settings."""
    return Formation(_formation.loads(source, name, settings))


def _warn(f: Formation) -> Formation:
    for w in f.warnings:
        warnings.warn(w, FormationWarning, stacklevel=3)
    return f


def load(path: Union[str, "os.PathLike[str]"]) -> Formation:
    """Reads and compiles a ``.formation`` file.

    A file that does not compile raises :class:`FormationError` (its ``str()`` is the
    program's diagnostic; ``line``, ``column``, ``code``, ``message`` locate the first
    error); a missing file ``FileNotFoundError``. The file's warnings are issued as
    :class:`FormationWarning`."""
    return _warn(Formation(_formation.load(os.fspath(path))))


def loads(text: str, name: str = "<string>") -> Formation:
    """Compiles the text of a ``.formation`` file; ``name`` is the file name that
    diagnostics and reports show."""
    return _warn(Formation(_formation.loads(text, name)))


class Report:
    """The result of :meth:`Formation.verify`.

    ``str(report)`` is the readable report ``formation verify`` prints; ``json`` is the
    document of ``formation verify --json``; ``claims`` a DataFrame of the claims."""

    __slots__ = ("_out", "_data")

    def __init__(self, out: Mapping[str, Any]) -> None:
        self._out = dict(out)
        self._data: Optional[Dict[str, Any]] = None

    @property
    def passed(self) -> bool:
        """No claim refuted and no numerical failure (the program would exit 0)."""
        return bool(self._out["passed"])

    @property
    def verdict(self) -> str:
        """``passed``, ``failed`` (a claim refuted) or ``numerical_failure``."""
        return str(self._out["verdict"])

    @property
    def exit_status(self) -> int:
        """The exit status ``formation verify`` ends with on this report (0, 1 or 3)."""
        return int(self._out["exit_status"])

    @property
    def json(self) -> str:
        """The JSON document of ``formation verify --json``."""
        return str(self._out["json"])

    @property
    def data(self) -> Dict[str, Any]:
        """The JSON document, parsed."""
        if self._data is None:
            self._data = json.loads(self.json)
        return self._data

    def claim(self, id: str) -> Dict[str, Any]:
        """One claim's record (statement, status, summary, evidence, ...)."""
        for c in self.data["claims"]:
            if c["id"] == id:
                return dict(c)
        raise KeyError(id)

    def __iter__(self) -> Iterator[Dict[str, Any]]:
        return iter(self.data["claims"])

    @property
    def claims(self) -> "pandas.DataFrame":
        """One row per claim: ``id, status, origin, summary, depends_on`` (and
        ``equation``, ``reason``), in the report's order."""
        pd = _pandas()
        rows = [
            {
                "id": c["id"],
                "status": c["status"],
                "origin": c["origin"],
                "summary": c["summary"],
                "depends_on": list(c["depends_on"]),
                "equation": c["equation"],
                "reason": c["reason"],
            }
            for c in self.data["claims"]
        ]
        columns = ["id", "status", "origin", "summary", "depends_on", "equation", "reason"]
        return pd.DataFrame(rows, columns=columns)

    def __str__(self) -> str:
        return str(self._out["text"])

    def __repr__(self) -> str:
        counts: Dict[str, int] = {}
        for c in self.data["claims"]:
            counts[c["status"]] = counts.get(c["status"], 0) + 1
        shown = ", ".join(f"{n} {s}" for s, n in counts.items())
        return f"<Report {self.data['file']!r}: {self.verdict}; {shown}>"


class Tuning:
    """The result of :meth:`Formation.tune`: the document of ``formation tune
    --json`` (``json``, ``data``; ``tuning["k1"]`` reads it), the ``.formation``
    fragment the program prints, and :meth:`apply` for the tuned copy."""

    __slots__ = ("_out", "data")

    def __init__(self, out: Mapping[str, Any]) -> None:
        self._out = dict(out)
        self.data: Dict[str, Any] = json.loads(self._out["json"])

    @property
    def json(self) -> str:
        """The JSON document of ``formation tune --json``."""
        return str(self._out["json"])

    @property
    def fragment(self) -> str:
        """The ``.formation`` fragment ``formation tune`` prints."""
        return str(self._out["fragment"])

    @property
    def feasible(self) -> bool:
        """Were gains found (false: the limits cannot be met; see ``data["explanation"]``)?"""
        return bool(self.data["feasible"])

    @property
    def gains(self) -> Dict[str, float]:
        """The kinematic gains chosen: ``k1``, ``k2``, ``eps_omega`` (empty if infeasible)."""
        return {k: self.data[k] for k in ("k1", "k2", "eps_omega") if self.data.get(k) is not None}

    @property
    def alpha(self) -> Optional[float]:
        """The certified exponential rate α of certificate U at the gains chosen."""
        a = self.data.get("alpha")
        return None if a is None else float(a)

    def __getitem__(self, key: str) -> Any:
        return self.data[key]

    def __str__(self) -> str:
        return self.fragment

    def __repr__(self) -> str:
        return f"<Tuning feasible={self.feasible} gains={self.gains} alpha={self.alpha}>"

    def apply(self, formation: Formation) -> Formation:
        """``formation`` with the tuned ``k1``, ``k2`` and ``eps_omega``."""
        if not self.feasible:
            raise ValueError("tune found no gains: " + "; ".join(self.data.get("explanation", [])))
        return formation.with_settings(**self.gains)
