"""The examples in `mrlab.validate.analysis` docstrings are run, so they stay true."""

import doctest
import importlib
import pkgutil

import pytest

import mrlab.validate.analysis as analysis

MODULES = sorted(m.name for m in pkgutil.iter_modules(analysis.__path__, analysis.__name__ + "."))


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"


def test_examples_are_found():
    attempted = {name: doctest.testmod(importlib.import_module(name), report=False).attempted for name in MODULES}
    with_examples = [n for n, a in attempted.items() if a]
    # fit, spectral, excitation, lag, steps and timebase carry examples; losing them is a regression
    assert len(with_examples) >= 6, attempted
