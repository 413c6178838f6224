"""A plain (non-editable) install finds the airframes and scenarios and flies them."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_wheel_carries_aircraft_and_scenarios(tmp_path):
    wheels = tmp_path / "wheels"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w", str(wheels)],
                           capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stderr
    (wheel,) = wheels.glob("testbed-*.whl")
    target = tmp_path / "site"
    inst = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target),
                           str(wheel)], capture_output=True, text=True, timeout=600)
    assert inst.returncode == 0, inst.stderr
    probe = (
        "import testbed.resources as r, testbed.scenario as s, numpy as np\n"
        "from testbed.sim.fdm import UavFdm\n"
        "print(r.aircraft_dir()); print(r.scenarios_dir())\n"
        "sc = s.load_scenario('paper_three_uav')\n"
        "f = UavFdm('rascal110', (37.41, -6.0, 0.0)); f.initialise(np.zeros(3) + [0, 0, 100], 0.0, 20.0)\n"
        "f.run(100); print(len(sc.uavs), round(f.state().airspeed_mps))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(target)
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300,
                         cwd=tmp_path, env=env)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.split()
    assert lines[0].startswith(str(target)) and lines[1].startswith(str(target)), lines
    assert lines[-2:] == ["3", "20"]
