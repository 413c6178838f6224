"""The `testbed` application: every command module registered on the one Typer app."""

from __future__ import annotations

from testbed.cli import batch as _batch  # noqa: F401  (registers batch, report)
from testbed.cli import run as _run  # noqa: F401  (registers check, run, fly, identify)
from testbed.cli import show as _show  # noqa: F401  (registers show)
from testbed.cli.common import app


def main() -> None:
    """Console-script entry point."""
    app()
