"""The command line: argument parsing and printing only (the one place that imports typer and
rich's console). `testbed.cli:main` is the console script."""

from testbed.cli.main import app, main

__all__ = ["app", "main"]
