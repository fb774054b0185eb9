"""The package's surface: the stubs cover the native module, the docstring example runs."""

import ast
import doctest
import pathlib

import ltvkit
from ltvkit import _native


def test_the_stubs_name_every_public_native_object():
    stub = pathlib.Path(ltvkit.__file__).with_name("_native.pyi")
    tree = ast.parse(stub.read_text())
    named = {node.name for node in tree.body if isinstance(node, (ast.ClassDef, ast.FunctionDef))}
    public = {name for name in dir(_native) if not name.startswith("_")}
    assert public <= named, public - named
    assert pathlib.Path(ltvkit.__file__).with_name("py.typed").exists()


def test_the_module_example_runs():
    failures, tried = doctest.testmod(ltvkit)
    assert tried > 0 and failures == 0


def test_every_public_function_has_a_numpy_style_docstring():
    for name in ltvkit.__all__:
        obj = getattr(ltvkit, name)
        if callable(obj) and not isinstance(obj, type):
            assert obj.__doc__, name
    for name in ["cosmic", "tv", "tune", "lqr"]:
        assert "Parameters" in getattr(ltvkit, name).__doc__, name


def test_the_readme_examples_run():
    repo = pathlib.Path(__file__).resolve().parents[3]
    for readme in [repo / "README.md", repo / "crates" / "ltvkit-py" / "README.md"]:
        text = readme.read_text()
        start = text.index("```python\n") + len("```python\n")
        code = text[start:text.index("```", start)]
        assert len(code.strip().splitlines()) <= 10, readme
        exec(compile(code, str(readme), "exec"), {"print": lambda *args: None})
