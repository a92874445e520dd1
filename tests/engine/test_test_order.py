"""SANE_TEST_ORDER: CI's newcomer run reverses the suite; anything else but forward is refused."""

from __future__ import annotations

import pytest

from tests import isolation


class _Item:
    def __init__(self, name):
        self.name = name


def _order(monkeypatch, value):
    items = [_Item(n) for n in "abc"]
    monkeypatch.setenv("SANE_TEST_ORDER", value)
    isolation.pytest_collection_modifyitems(None, None, items)
    return "".join(i.name for i in items)


def test_reverse_runs_the_suite_backwards(monkeypatch):
    assert _order(monkeypatch, "reverse") == "cba"
    assert _order(monkeypatch, "") == _order(monkeypatch, "forward") == "abc"


def test_an_unknown_order_is_refused(monkeypatch):
    with pytest.raises(ValueError, match="SANE_TEST_ORDER"):
        _order(monkeypatch, "random")
