"""Test options: `--all-seeds` also runs the tests marked `all_seeds` (the separation regression's
seeds beyond the first, which CI's time budget leaves out; `python -m pytest -q --all-seeds`)."""

from __future__ import annotations

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--all-seeds", action="store_true", default=False,
                     help="also run the tests marked all_seeds (every seed of the separation regression)")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--all-seeds"):
        return
    skip = pytest.mark.skip(reason="a further seed of the separation regression: run with --all-seeds")
    for item in items:
        if "all_seeds" in item.keywords:
            item.add_marker(skip)
