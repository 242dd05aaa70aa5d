"""Shared fixtures: the repository, the `formation` program built from it (the
oracle the package is compared with), and the examples."""

import os
import signal
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "examples").glob("*.formation"))

# The readable reports wrap at COLUMNS: the same width for the program and the package.
os.environ["COLUMNS"] = "100"
os.environ.pop("NO_COLOR", None)


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def cli() -> Path:
    """The `formation` program of this checkout (`FORMATION_BIN`, else built by cargo)."""
    given = os.environ.get("FORMATION_BIN")
    if given:
        return Path(given)
    subprocess.run(["cargo", "build", "--quiet", "--bin", "formation"], cwd=ROOT, check=True)
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    if not target.is_absolute():
        target = ROOT / target
    return target / "debug" / "formation"


@pytest.fixture
def sigint_raises():
    """SIGINT raises KeyboardInterrupt, as in an interactive Python or a Jupyter kernel.
    A process started in the background by a shell without job control inherits
    SIGINT ignored, and Python then leaves it ignored: CI may run us so."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@pytest.fixture(autouse=True)
def in_root(monkeypatch):
    """Paths relative to the repository, as the program's reports show them."""
    monkeypatch.chdir(ROOT)


def run_cli(cli: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess:
    env = dict(os.environ, COLUMNS="100")
    p = subprocess.run([str(cli), *args], cwd=ROOT, env=env, capture_output=True, text=True)
    if check and p.returncode not in (0, 1):
        raise AssertionError(f"formation {' '.join(args)} exited {p.returncode}: {p.stderr}")
    return p
