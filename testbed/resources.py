"""Where the project's data folders are: `aircraft/` and `scenarios/`.

In a source checkout (or an editable install) they sit at the repository's top level; a wheel
carries copies under `testbed/_data/`. Both layouts are looked for, the packaged one first.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def _data_dir(name: str) -> Path:
    for candidate in (_PACKAGE / "_data" / name, _PACKAGE.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"cannot find the testbed's {name}/ folder next to {_PACKAGE}")


def aircraft_dir() -> Path:
    """The folder holding one sub-folder per JSBSim airframe written for this project."""
    return _data_dir("aircraft")


def scenarios_dir() -> Path:
    """The folder of the scenario library (TOML files)."""
    return _data_dir("scenarios")


def scenario_path(name_or_path: str | Path) -> Path:
    """Resolve a scenario argument: an existing file, or the stem of a library scenario.

    Only examines paths (os.stat), never opens them: the loader refuses what is not a regular
    file. A name the system cannot look up (too long, a NUL) is returned as it is, for the loader
    to report.
    """
    p = Path(name_or_path)
    try:
        if p.is_file():
            return p
        lib = scenarios_dir() / f"{p.stem}.toml"
        if p.suffix in ("", ".toml") and len(p.parts) == 1 and lib.is_file():
            return lib
    except (OSError, ValueError):
        pass
    return p  # the loader reports the missing file with its name


DEFAULT_SCENARIO = "paper_three_uav"
