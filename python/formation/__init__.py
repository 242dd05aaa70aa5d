"""formation: formation path following for unicycle robots, from Python.

Describe a formation in a ``.formation`` file, simulate it into a DataFrame, check
every claim of the theory on it (``verify``), choose gains (``tune``), and run
sweeps and verify campaigns on local threads or on a Dask cluster. Every call runs
the same Rust code as the ``formation`` program and returns the same results::

    import formation
    f = formation.load("examples/fig4.formation")
    df = f.simulate()                 # one row per (t, robot), the CLI's long layout
    report = f.verify()               # report.passed, report.claims, str(report)
    table = formation.sweep(f, {"k1": [0.5, 1.0, 2.0]})

See docs/python.md in the repository for the whole guide.
"""

from ._formation import CLAIMS, SETTINGS, FormationError, NumericalFailure, __version__
from ._api import Arrays, Formation, FormationWarning, Report, Tuning, load, loads
from ._campaign import sweep, verify_many

__all__ = [
    "CLAIMS",
    "SETTINGS",
    "Arrays",
    "Formation",
    "FormationError",
    "FormationWarning",
    "NumericalFailure",
    "Report",
    "Tuning",
    "__version__",
    "load",
    "loads",
    "sweep",
    "verify_many",
]
