"""The package is typed: `py.typed` ships, and the stubs of the extension name exactly
what the extension defines (a function or method added in Rust without its stub, or a
stub left behind, fails here)."""

import ast
import inspect
from pathlib import Path

import formation
from formation import _formation

PACKAGE = Path(formation.__file__).parent


def stub_names():
    tree = ast.parse((PACKAGE / "_formation.pyi").read_text())
    top, members = set(), {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            top.add(node.name)
        elif isinstance(node, ast.AnnAssign):
            top.add(node.target.id)
        if isinstance(node, ast.ClassDef):
            members[node.name] = {
                n.name if isinstance(n, ast.FunctionDef) else n.target.id
                for n in node.body
                if isinstance(n, (ast.FunctionDef, ast.AnnAssign))
            }
    return top, members


def test_the_package_ships_its_type_information():
    assert (PACKAGE / "py.typed").is_file()
    assert (PACKAGE / "_formation.pyi").is_file()


def test_the_stubs_name_what_the_extension_defines():
    top, members = stub_names()
    defined = {n for n in dir(_formation) if not n.startswith("_")} | {"__version__"}
    assert top == defined
    ours = {n for n in dir(_formation.Formation) if not n.startswith("_")}
    assert members["Formation"] == ours
    error_fields = {"file", "line", "column", "end_line", "end_column", "code", "message", "help", "errors"}
    assert members["FormationError"] == error_fields


def test_the_public_api_is_documented_and_annotated():
    for name in formation.__all__:
        obj = getattr(formation, name)
        if inspect.isclass(obj) or inspect.isfunction(obj):
            assert obj.__doc__, name
        if inspect.isfunction(obj):
            sig = inspect.signature(obj)
            assert sig.return_annotation is not inspect.Signature.empty, name
    for name, member in inspect.getmembers(formation.Formation):
        if not name.startswith("_"):
            assert member.__doc__, f"Formation.{name}"
