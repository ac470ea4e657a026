"""Every docstring example in the package runs (STYLE: runnable examples for public functions)."""

import doctest
import importlib
import pkgutil

import pytest

import metricwrap
import metricwrap.agents
import metricwrap.metrics

SKIP = {"metricwrap.cli"}  # examples there are shell commands, not doctests


def modules():
    # metrics/ and agents/ live in their own folders (package-dir mapping): walk them too
    for package in (metricwrap, metricwrap.metrics, metricwrap.agents):
        yield package.__name__
        for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            if info.name not in SKIP:
                yield info.name


@pytest.mark.parametrize("name", sorted(set(modules())))
def test_docstring_examples_run(name, monkeypatch):
    monkeypatch.chdir(metricwrap.__path__[0] + "/..")  # examples use repository-relative paths
    try:
        module = importlib.import_module(name)
    except ImportError as err:  # an optional extra that is not installed
        pytest.skip(str(err))
    for extra in getattr(module, "__doctest_requires__", ()):  # examples that need an extra
        pytest.importorskip(extra, reason=f"{name}'s examples need {extra}")
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
