"""The command line: defaults, outputs and exit codes (0 ok, 1 loss of separation, 2 bad input)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "testbed.cli", *args], capture_output=True, text=True,
                          timeout=600, cwd=cwd)


def test_run_defaults_to_the_paper_scenario(tmp_path):
    res = cli("run", "--no-rrd", "--particles", "200", cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    metrics = json.loads((tmp_path / "runs" / "paper_three_uav-s0.json").read_text())
    assert metrics["scenario"] == "paper_three_uav" and metrics["resolver"] == "paper"
    assert metrics["avoidance"] is True and metrics["status"] == "ok" and metrics["rrd"] is None
    assert "UAV1-UAV2" in res.stdout
    assert not (tmp_path / "runs" / "paper_three_uav-s0.rrd").exists()


def test_head_on_exits_one_and_says_infeasible(tmp_path):
    res = cli("run", "head_on", "--seed", "1", "--no-rrd", "--particles", "100", "--out", str(tmp_path))
    assert res.returncode == 1, res.stdout + res.stderr
    metrics = json.loads((tmp_path / "head_on-s1.json").read_text())
    assert metrics["status"] == "infeasible" and metrics["los_events"] >= 1
    assert "infeasible" in res.stdout


@pytest.mark.parametrize("args, words", [
    (("run", "no_such_scenario"), "no such scenario"),
    (("run", "--particles", "0"), "--particles"),
    (("run", "--resolver", "magic"), "magic"),
    (("run", "--seed", "-3"), "--seed"),
    (("fly", "no_such_scenario"), "no such scenario"),
    (("show", "absent.rrd"), "absent.rrd"),
])
def test_bad_input_exits_two_with_one_line(args, words, tmp_path):
    res = cli(*args, cwd=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and words in lines[0], res.stderr
    assert "Traceback" not in res.stderr


def test_identify_writes_a_model_file_the_predictor_reads(tmp_path):
    from testbed.predict.model import ModelParams, load_params

    out = tmp_path / "rascal110" / "model.toml"
    res = cli("identify", "rascal110", "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert "a_psi" in res.stdout and "RMS" in res.stdout
    params = load_params(out.parent)
    assert params != ModelParams()  # fitted, not the draft's defaults
    bad = cli("identify", "no_such_plane")
    assert bad.returncode == 2 and "no_such_plane" in bad.stderr
