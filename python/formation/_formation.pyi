"""Type stubs of the Rust extension ``formation._formation`` (internal: use ``formation``)."""

from typing import Any, Dict, List, Optional, Tuple

__version__: str
SETTINGS: List[str]
CLAIMS: List[str]

class FormationError(Exception):
    file: Optional[str]
    line: Optional[int]
    column: Optional[int]
    end_line: Optional[int]
    end_column: Optional[int]
    code: Optional[str]
    message: Optional[str]
    help: Optional[str]
    errors: List[Dict[str, Any]]

class NumericalFailure(RuntimeError): ...

class Formation:
    @property
    def name(self) -> str: ...
    @property
    def source(self) -> str: ...
    @property
    def settings(self) -> List[Tuple[str, float]]: ...
    @property
    def formation_name(self) -> str: ...
    @property
    def robots(self) -> List[str]: ...
    @property
    def dynamic(self) -> bool: ...
    @property
    def warnings(self) -> List[str]: ...
    @property
    def simulation(self) -> Dict[str, Any]: ...
    def with_settings(self, settings: List[Tuple[str, float]]) -> "Formation": ...
    def simulate(
        self,
        t_end: Optional[float] = None,
        output_step: Optional[float] = None,
        rtol: Optional[float] = None,
        atol: Optional[float] = None,
        method: Optional[str] = None,
        long: bool = True,
    ) -> Dict[str, Any]: ...
    def verify(
        self,
        samples: Optional[int] = None,
        seed: Optional[int] = None,
        only: Optional[List[str]] = None,
        margins: bool = False,
    ) -> Dict[str, Any]: ...
    def tune(self) -> Dict[str, str]: ...

def load(path: str) -> Formation: ...
def loads(text: str, name: str = "<string>", settings: List[Tuple[str, float]] = ...) -> Formation: ...
def parse_sweep(text: str) -> Tuple[str, List[float]]: ...
def sweep_plan(formation: Formation, grid: List[Tuple[str, List[float]]]) -> List[List[float]]: ...
def run_points(
    formation: Formation,
    names: List[str],
    points: List[List[float]],
    converged_below: float = 0.05,
    threads: Optional[int] = None,
) -> str: ...
def verify_many(
    formations: List[Formation],
    samples: Optional[int] = None,
    seed: Optional[int] = None,
    only: Optional[List[str]] = None,
    threads: Optional[int] = None,
) -> List[Dict[str, Any]]: ...
