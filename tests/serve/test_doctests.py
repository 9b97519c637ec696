"""The examples in the docstrings of the console's and the recordings' modules run."""

from __future__ import annotations

import doctest
import importlib
import warnings

import pytest

from tests.conftest import ROOT

MODULES = ["bnmrta.serve.view", "bnmrta.serve.auth", "bnmrta.serve.live",
           "bnmrta.runtime.sim", "bnmrta.report.mcap", "bnmrta.report.animation"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)          # the examples name missions/ relative to the repository
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
