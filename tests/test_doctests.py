"""The API reference lives in the docstrings: every name in `mesocircuit.__all__` carries a numpydoc
docstring (a summary line, Parameters, Returns, Examples; Attributes for result classes), and every
example in them runs here as a doctest, as `make test` runs it."""

import doctest
import inspect
import re

import pytest

import mesocircuit as mc


def _is_exception(obj) -> bool:
    """Exceptions are raised, not built by users: a summary and an example suffice."""
    return isinstance(obj, type) and issubclass(obj, BaseException)


def _doc(name: str) -> str:
    return inspect.getdoc(getattr(mc, name)) or ""


def _has_section(doc: str, title: str) -> bool:
    return re.search(rf"^{title}\n-{{{len(title)}}}\s*$", doc, flags=re.MULTILINE) is not None


def _parameters(obj) -> list:
    try:
        signature = inspect.signature(obj)
    except (TypeError, ValueError):
        return []
    return [p for p in signature.parameters.values() if p.name != "self"]


def _returns(obj) -> bool:
    """A function returns something unless its annotation says None."""
    try:
        annotation = inspect.signature(obj).return_annotation
    except (TypeError, ValueError):
        return True
    return annotation not in (None, "None", type(None))


@pytest.mark.parametrize("name", sorted(mc.__all__))
def test_every_public_name_has_a_numpydoc_docstring(name):
    obj = getattr(mc, name)
    doc = _doc(name)
    assert doc, f"{name} has no docstring"
    summary = doc.splitlines()[0]
    assert summary.strip() and (len(doc.splitlines()) == 1 or not doc.splitlines()[1].strip()), \
        f"{name}: the docstring must open with a one-line summary followed by a blank line"
    missing = []
    if not _has_section(doc, "Examples"):
        missing.append("Examples")
    if inspect.isclass(obj):
        if not _is_exception(obj) and not (_has_section(doc, "Attributes") or _has_section(doc, "Parameters")):
            missing.append("Attributes")
    else:
        if _parameters(obj) and not _has_section(doc, "Parameters"):
            missing.append("Parameters")
        if _returns(obj) and not _has_section(doc, "Returns"):
            missing.append("Returns")
    assert not missing, f"{name}: the docstring lacks the section(s) {', '.join(missing)}"
    # the reference stands on its own: it names the conventions, not the notes or files behind them
    for word in ("DESIGN.md", "../shared"):
        assert word not in doc, f"{name}: the docstring refers to {word}; say what it says instead"


def _documented_parameters(doc: str) -> list:
    """The names the Parameters section documents ("a, b : type" documents a and b; "**options" options)."""
    match = re.search(r"^Parameters\n-+\n(.*?)(?=^\w[\w ]*\n-+\n|\Z)", doc, flags=re.MULTILINE | re.DOTALL)
    if match is None:
        return []
    names = []
    for line in match.group(1).splitlines():
        if line and not line[0].isspace():
            names += [n.strip().lstrip("*") for n in line.split(" : ")[0].split(",")]
    return names


@pytest.mark.parametrize("name", sorted(mc.__all__))
def test_documented_parameters_are_the_signatures(name):
    """A parameter renamed, added or dropped shows here until its docstring follows."""
    obj = getattr(mc, name)
    doc = _doc(name)
    if not _has_section(doc, "Parameters"):
        return
    documented = _documented_parameters(doc)
    actual = [p.name for p in _parameters(obj)]
    assert sorted(documented) == sorted(actual), f"{name}: documents {documented}, the signature has {actual}"


@pytest.mark.parametrize("name", sorted(mc.__all__))
def test_docstring_examples_run(name):
    obj = getattr(mc, name)
    finder = doctest.DocTestFinder(recurse=False, exclude_empty=True)
    tests = finder.find(obj, name=f"mesocircuit.{name}", globs={"mc": mc, "mesocircuit": mc})
    assert tests and tests[0].examples, f"{name}: no doctest examples"
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    report = []
    for test in tests:
        runner.run(test, out=report.append)
    results = runner.summarize(verbose=False)
    assert results.failed == 0, "".join(report)
