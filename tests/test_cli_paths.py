"""CLI paths beyond the basic commands: text output, loads, free rotations, benches, quiet mode, interrupts."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from shoulder_drake.cli import main


def test_text_outputs_name_their_numbers(capsys):
    assert main(["paths", "--elevation-deg", "30", "--muscles", "SSP1,DEL3"]) == 0
    out = capsys.readouterr().out
    assert "SSP1" in out and "DEL3" in out and "moment arms in mm" in out
    assert main(["forces", "--method", "sum-force2", "--elevation-deg", "30"]) == 0
    out = capsys.readouterr().out
    assert "status solved" in out and "joint reaction" in out and "cuff supplement" in out


def test_force_at_a_point_equals_the_same_torque(capsys):
    """A joint-frame force at a point and the torque it makes about the head centre need the same muscle moment."""
    F, p = np.array([0.0, 0.0, -20.0]), np.array([0.0, 0.0, -0.3])
    base = ["forces", "--method", "sum-force2", "--elevation-deg", "40", "--frame", "joint", "--json", "--quiet"]
    assert main(base + ["--force-N", "0,0,-20", "--point-m", "0,0,-0.3"]) == 0
    a = json.loads(capsys.readouterr().out)
    from shoulder_drake.anatomy import Pose

    pose = Pose.from_degrees(0, 40, 0)
    tau = np.cross(pose.R_JH @ p, F)
    assert main(base + ["--torque-Nm", ",".join(f"{v:.12g}" for v in tau)]) == 0
    b = json.loads(capsys.readouterr().out)
    assert np.allclose(a["external_moment_Nm"], b["external_moment_Nm"], atol=1e-9)
    # The force also pushes on the joint; the torque does not.
    assert not np.allclose(a["joint_reaction_N"]["J"], b["joint_reaction_N"]["J"])


def test_thorax_frame_torque_is_rotated_by_the_rhythm(capsys):
    from shoulder_drake.anatomy.frames import thorax_to_joint

    base = ["forces", "--method", "sum-force2", "--elevation-deg", "60", "--json", "--quiet"]
    assert main(base + ["--torque-Nm", "0,2,0"]) == 0
    thorax = json.loads(capsys.readouterr().out)
    t_J = thorax_to_joint(np.array([0.0, 2.0, 0.0]), np.radians(60))
    assert main(base + ["--torque-Nm", ",".join(f"{v:.12g}" for v in t_J), "--frame", "joint"]) == 0
    joint = json.loads(capsys.readouterr().out)
    assert np.allclose(thorax["external_moment_Nm"], joint["external_moment_Nm"], atol=1e-12)


def test_equilibrium_free_rotations(capsys):
    assert main(["equilibrium", "--elevation-deg", "30", "--method", "asfe", "--stability", "ratio",
                 "--free-rotations", "--json", "--quiet"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["status"] == "converged" and len(d["rotation_deg"]) == 3
    # Muscles and contact balance the moment about the head centre too, not only the force.
    assert d["residual_moment_Nm"] < 0.05 and d["residual_N"] < 0.05 * d["contact_force_N"]


def test_bench_wrapping_and_forces_report_their_figures(capsys):
    assert main(["bench", "wrapping", "--poses", "3", "--json", "--quiet"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert {"warm_median_ms_per_segment_pose", "cold_pose_s"} <= set(d)
    assert all(v > 0 for k, v in d.items() if k.endswith(("_ms_per_segment_pose", "_s")) and isinstance(v, float))
    assert main(["bench", "forces"]) == 0
    out = capsys.readouterr().out
    assert "asfe_ms_per_pose" in out and "comparison_balanced_fraction" in out


def test_quiet_elevation_prints_nothing(tmp_path):
    r = subprocess.run([sys.executable, "-m", "shoulder_drake.cli", "elevation", "--out", str(tmp_path / "D"),
                        "--elevations-deg", "20", "30", "10", "--methods", "sum-force2", "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr == ""
    assert (tmp_path / "D" / "elevation.csv").is_file() and (tmp_path / "D" / "fig38_joint_reaction.png").is_file()
    # Nothing half-written is left behind beside the outputs.
    assert not [p for p in (tmp_path / "D").iterdir() if p.name.endswith(".partial")]


def test_quiet_silences_drake_too():
    """Drake's own INFO lines (Meshcat's "listening" message) follow --quiet."""
    r = subprocess.run([sys.executable, "-m", "shoulder_drake.cli", "view", "--elevation-deg", "30", "--port", "0",
                        "--duration", "0", "--quiet"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stderr == "", r.stderr
    assert "meshcat: http://localhost:" in r.stdout


def _children(pid: int) -> list[int]:
    try:
        out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    except FileNotFoundError:  # pragma: no cover - procps is on every Debian machine
        pytest.skip("pgrep is not available")
    return [int(x) for x in out.split()]


def test_interrupt_exits_fast_and_leaves_no_child(tmp_path):
    """Ctrl-C during the stability table: exit 130 within 5 s, no worker process left behind."""
    env = dict(os.environ, SHOULDER_DRAKE_CACHE=str(tmp_path / "cache"))  # empty: the table is computed
    proc = subprocess.Popen([sys.executable, "-m", "shoulder_drake.cli", "elevation", "--out", str(tmp_path / "D"),
                             "--processes", "2"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        kids: list[int] = []
        while time.time() < deadline and not kids:  # wait until the pool's workers exist
            time.sleep(0.2)
            kids = _children(proc.pid)
            assert proc.poll() is None, proc.communicate()
        assert kids, "no worker processes were started"
        proc.send_signal(signal.SIGINT)
        t0 = time.time()
        proc.wait(timeout=5)
        assert time.time() - t0 < 5
    finally:
        if proc.poll() is None:
            proc.kill()
    _, err = proc.communicate()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    time.sleep(0.5)
    alive = [k for k in kids if os.path.exists(f"/proc/{k}") and "zombie" not in open(f"/proc/{k}/status").read()]
    assert not alive, alive
