"""Bad and edge inputs: named errors, never tracebacks or silently wrong numbers (issue 11).

The CLI table runs each command in-process with ``--quiet``: it must exit 2
and print exactly one line, ``shoulder-drake <cmd>: error: ...``, naming
what was wrong.  The API table checks the same at the Python level.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import shoulder_drake as sd
from shoulder_drake.cli import main
from shoulder_drake.errors import InputError


def _forces_file(tmp_path, text: str):
    p = tmp_path / "forces.json"
    p.write_text(text)
    return str(p)


def _out_is_file(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    return str(f)


def _out_below_file(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    return str(f / "D")


# (id, argv builder (tmp_path -> argv), text the message must contain)
CLI_CASES = [
    ("force without point", lambda t: ["forces", "--force-N", "0,0,-10"], "--point-m"),
    ("point without force", lambda t: ["forces", "--point-m", "0,0,-0.3"], "--force-N"),
    ("hand load with torque", lambda t: ["forces", "--torque-Nm", "0,0,1", "--hand-load-N", "10"], "--hand-load-N"),
    ("hand load with force", lambda t: ["forces", "--force-N", "0,0,-1", "--point-m", "0,0,-0.3",
                                        "--hand-load-N", "5"], "--hand-load-N"),
    ("negative hand load", lambda t: ["forces", "--hand-load-N", "-5"], "--hand-load-N"),
    ("nan hand load", lambda t: ["forces", "--hand-load-N", "nan"], "--hand-load-N"),
    ("nan elevation", lambda t: ["paths", "--elevation-deg", "nan"], "--elevation-deg"),
    ("elevation out of range", lambda t: ["paths", "--elevation-deg", "200"], "deg"),
    ("axial out of range", lambda t: ["paths", "--axial-deg", "120"], "--axial-deg"),
    ("plane 180 at rest is an axial turn", lambda t: ["paths", "--plane-deg", "180"], "deg"),
    ("unknown muscle", lambda t: ["paths", "--muscles", "SSP1,NOPE"], "NOPE"),
    ("empty muscle list", lambda t: ["paths", "--muscles", ","], "muscles"),
    ("unknown disabled id", lambda t: ["forces", "--disable", "XYZ"], "XYZ"),
    ("forces json: unknown id", lambda t: ["equilibrium", "--forces-json", _forces_file(t, '{"XYZ": 3}')], "XYZ"),
    ("forces json: negative", lambda t: ["equilibrium", "--forces-json", _forces_file(t, '{"SSP1": -3}')], ">= 0"),
    ("forces json: absurd", lambda t: ["equilibrium", "--forces-json", _forces_file(t, '{"SSP1": 1e200}')],
     "at most"),
    ("forces json: text", lambda t: ["equilibrium", "--forces-json", _forces_file(t, '{"SSP1": "abc"}')], "SSP1"),
    ("forces json: null", lambda t: ["equilibrium", "--forces-json", _forces_file(t, '{"SSP1": null}')], "SSP1"),
    ("forces json: NaN", lambda t: ["equilibrium", "--forces-json", _forces_file(t, '{"SSP1": NaN}')], "NaN"),
    ("forces json: bool", lambda t: ["equilibrium", "--forces-json", _forces_file(t, '{"SSP1": true}')], "SSP1"),
    ("forces json: list", lambda t: ["equilibrium", "--forces-json", _forces_file(t, '[1, 2]')], "JSON object"),
    ("forces json: forces_N number", lambda t: ["equilibrium", "--forces-json",
                                                _forces_file(t, '{"forces_N": 5}')], "JSON object"),
    ("forces json: not JSON", lambda t: ["equilibrium", "--forces-json", _forces_file(t, '{"SSP1": 3')], "JSON"),
    ("forces json: missing file", lambda t: ["equilibrium", "--forces-json", str(t / "none.json")], "none.json"),
    ("forces json with --disable", lambda t: ["equilibrium", "--forces-json", _forces_file(t, '{"SSP1": 3}'),
                                              "--disable", "SSP2"], "--disable"),
    ("version nan", lambda t: ["elevation", "--out", str(t / "D"), "--glenoid-version-deg", "nan"],
     "--glenoid-version-deg"),
    ("version absurd", lambda t: ["elevation", "--out", str(t / "D"), "--glenoid-version-deg", "1e6"],
     "--glenoid-version-deg"),
    ("too many poses", lambda t: ["elevation", "--out", str(t / "D"), "--elevations-deg", "0", "80", "1e-9"],
     "at most"),
    ("elevations reversed", lambda t: ["elevation", "--out", str(t / "D"), "--elevations-deg", "40", "10", "10"],
     "--elevations-deg"),
    ("unknown method", lambda t: ["elevation", "--out", str(t / "D"), "--methods", "asfe,nope"], "method"),
    ("out is empty", lambda t: ["elevation", "--out", ""], "--out"),
    ("out is a file", lambda t: ["elevation", "--out", _out_is_file(t)], "file"),
    ("out below a file", lambda t: ["elevation", "--out", _out_below_file(t)], "file"),
    ("zero processes", lambda t: ["elevation", "--out", str(t / "D"), "--processes", "0"], "--processes"),
    ("margin above one", lambda t: ["elevation", "--out", str(t / "D"), "--stability-margin", "1.5"],
     "--stability-margin"),
    ("stability ratios: zero processes", lambda t: ["stability-ratios", "--processes", "0"], "--processes"),
    ("stability ratios: zero compression", lambda t: ["stability-ratios", "--compression-N", "0"],
     "--compression-N"),
    ("view elevation", lambda t: ["view", "--elevation-deg", "200"], "--elevation-deg"),
    ("view port", lambda t: ["view", "--port", "99999"], "--port"),
    ("body mass absurd", lambda t: ["elevation", "--out", str(t / "D"), "--body-mass-kg", "1e300"],
     "--body-mass-kg"),
    ("missing mesh", lambda t: ["anatomy", "--humerus-mesh", str(t / "x.stl")], "humerus_mesh"),
    ("bench poses", lambda t: ["bench", "wrapping", "--poses", "0"], "--poses"),
    ("bad vector", lambda t: ["anatomy", "--scapula-joint-center-m", "1,2"], "scapula-joint-center-m"),
    ("unknown command", lambda t: ["frobnicate"], "invalid choice"),
]


@pytest.mark.parametrize("name, argv, needle", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_cli_bad_input_gives_one_line_and_exit_2(name, argv, needle, tmp_path, capsys):
    args = argv(tmp_path)
    if args[0] != "frobnicate" and "--quiet" not in args:
        args = args + ["--quiet"]
    with pytest.raises(SystemExit) as exc_info:
        raise SystemExit(main(args))
    assert exc_info.value.code == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "error:" in lines[0], err
    assert "Traceback" not in err
    assert needle in lines[0], lines[0]


def test_out_problems_are_found_before_any_work(tmp_path, capsys, monkeypatch):
    """The output folder is checked before the anatomy is even loaded."""
    import shoulder_drake.cli as cli

    monkeypatch.setattr(cli, "_anatomy", lambda args: pytest.fail("work started before --out was checked"))
    assert main(["elevation", "--out", _out_is_file(tmp_path), "--quiet"]) == 2


def test_forces_json_is_strict(capsys):
    """NaN/Infinity never reach a --json output: they are null, and the status says why."""
    for argv in (["forces", "--stability", "geometric", "--elevation-deg", "0"],
                 ["forces", "--torque-Nm", "0,0,0", "--frame", "joint"]):
        assert main(argv + ["--json", "--quiet"]) == 0
        text = capsys.readouterr().out
        json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c} in {argv}"))


def test_duplicate_ids_are_reported_once(capsys):
    assert main(["paths", "--elevation-deg", "30", "--muscles", "SSP1,SSP1", "--json", "--quiet"]) == 0
    assert [s["id"] for s in json.loads(capsys.readouterr().out)["segments"]] == ["SSP1"]


def test_cli_quotes_degrees_not_radians(capsys):
    assert main(["paths", "--elevation-deg", "200", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "deg" in err and "rad" not in err


# -- API ------------------------------------------------------------------------

def _problem(anatomy, **kw):
    from shoulder_drake.forces import ForceProblem, arm_weight

    pose = sd.Pose(0.0, math.radians(30.0), 0.0)
    K = 3
    args = dict(pose=pose, ids=["a", "b", "c"], moment_arms_m=np.full((K, 3), 0.01), lines_of_action=np.tile(
        [0.0, 0.0, 1.0], (K, 1)), pcsa_m2=np.full(K, 1e-4), load=arm_weight(pose))
    args.update(kw)
    return ForceProblem.from_arrays(args.pop("pose"), args.pop("ids"), args.pop("moment_arms_m"),
                                    args.pop("lines_of_action"), args.pop("pcsa_m2"), args.pop("load"), **args)


API_CASES = [
    ("rotator_cuff of the wrong length", lambda a: _problem(a, rotator_cuff=[True]), "rotator_cuff"),
    ("fmax of the wrong length", lambda a: _problem(a, fmax_N=[1.0]), "fmax_N"),
    ("no segments", lambda a: _problem(a, ids=[], moment_arms_m=np.zeros((0, 3)),
                                       lines_of_action=np.zeros((0, 3)), pcsa_m2=np.zeros(0)), "segment"),
    ("stability of the wrong type", lambda a: sd.solve_forces(_problem(a), "asfe", stability=42), "stability"),
    ("unknown method", lambda a: sd.solve_forces(_problem(a), "nope"), "method"),
    ("tangential load axis", lambda a: __import__("shoulder_drake.forces.loads", fromlist=["x"]).tangential_load(
        sd.Pose(), "sideways", 1.0), "axis"),
    ("pose plane 180 at rest", lambda a: sd.Pose(math.pi, 0.0, 0.0), "axial"),
    ("study hand load negative", lambda a: sd.elevation_study(a, [0.5], hand_load_N=-1.0), "hand_load_N"),
    ("study too many poses", lambda a: sd.elevation_study(a, np.linspace(0, 1, 5000)), "at most"),
    ("study zero processes", lambda a: sd.elevation_study(a, [0.5], processes=0), "processes"),
    ("study scalar elevation ok but nan", lambda a: sd.elevation_study(a, float("nan")), "elevations_rad"),
    ("given forces negative", lambda a: sd.forces.given_solution(_problem(a), {"a": -1.0}), ">= 0"),
]


@pytest.mark.parametrize("name, call, needle", API_CASES, ids=[c[0] for c in API_CASES])
def test_api_bad_input_raises_input_error(name, call, needle, anatomy):
    with pytest.raises(InputError, match=needle):
        call(anatomy)


def test_asfe_infeasible_is_never_stable(anatomy, scaption_sweep):
    from shoulder_drake.forces import ForceProblem, torque

    prob = ForceProblem.from_paths(anatomy, scaption_sweep[1], torque([0.0, 0.0, 400.0]))
    sol = sd.solve_forces(prob, "asfe", "ratio")
    assert sol.status == "infeasible" and sol.stable is False


def _set(row_id: str, **cells):
    return lambda rows: rows[row_id].update({k: str(v) for k, v in cells.items()})


def test_absurd_table_coordinate_is_refused_when_read(muscle_table, capsys):
    bad = muscle_table(_set("SSC2", org_x=1e6))
    assert main(["anatomy", "--muscle-table", str(bad), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "SSC2" in err and "org_x" in err


def test_poor_registration_stops_the_cli_unless_accepted(muscle_table, capsys):
    bad = muscle_table(_set("SSC2", org_x=2.5))
    assert main(["anatomy", "--muscle-table", str(bad), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--accept-poor-registration" in err and "RMS" in err
    assert main(["anatomy", "--muscle-table", str(bad), "--accept-poor-registration", "--json", "--quiet"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["registration"]["gate_skipped"] is True and rep["registration"]["problems"]


def test_non_utf8_table_is_a_named_error(tmp_path, capsys):
    p = tmp_path / "latin1.csv"
    p.write_bytes("id,name\nSSP1,M\xfcller\n".encode("latin-1"))
    assert main(["anatomy", "--muscle-table", str(p), "--quiet"]) == 2
    assert "UTF-8" in capsys.readouterr().err


def test_garbage_stl_is_not_a_readable_mesh(tmp_path, capsys):
    p = tmp_path / "garbage.stl"
    p.write_bytes(np.random.default_rng(0).bytes(2000))
    assert main(["anatomy", "--humerus-mesh", str(p), "--quiet"]) == 2
    assert "not a readable mesh" in capsys.readouterr().err


# -- caches and outputs ----------------------------------------------------------

def _cli(args, env_extra, timeout=300):
    import os
    import subprocess
    import sys

    env = dict(os.environ, **env_extra)
    return subprocess.run([sys.executable, "-m", "shoulder_drake.cli", *args], env=env, capture_output=True,
                          text=True, timeout=timeout)


def test_cache_path_that_is_a_file_is_a_named_error(tmp_path):
    f = tmp_path / "not_a_folder"
    f.write_text("x")
    r = _cli(["paths", "--elevation-deg", "30", "--quiet"], {"SHOULDER_DRAKE_CACHE": str(f)})
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "is a file" in lines[0] and "SHOULDER_DRAKE_CACHE" in lines[0], r.stderr


def test_damaged_compiled_kernel_cache_is_rebuilt(tmp_path):
    """A truncated numba cache index (UnpicklingError) and garbage code (EOFError) are rebuilt with a warning."""
    code = ("import numpy as np; from shoulder_drake.forces._asfe_kernel import run_one_checked as f; "
            "print(f(np.ones((2, 3)), np.ones(2), np.ones(2, bool), np.ones(2), np.zeros(3), np.zeros(2), "
            "0.5, 0.05, 1e-3, 10, 5, 0.05, 0.9, 1e-3, 0.2, 0.1)[1])")
    import os
    import subprocess
    import sys

    env = dict(os.environ, SHOULDER_DRAKE_CACHE=str(tmp_path))
    env.pop("NUMBA_CACHE_DIR", None)

    def run():
        return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)

    assert run().returncode == 0
    index = list((tmp_path / "numba").rglob("_asfe_kernel.run_one*.nbi"))
    assert index, list(tmp_path.rglob("*"))
    for damage in (lambda p: p.write_bytes(p.read_bytes()[:20]), lambda p: p.write_bytes(b"")):
        damage(index[0])
        r = run()
        assert r.returncode == 0 and r.stdout.strip() == "0", r.stderr
        assert "damaged" in r.stderr
    assert run().stderr == ""  # rebuilt: the next run trusts it again


def test_two_writers_into_one_folder_never_mix(tmp_path):
    """Outputs move in together under a lock: the folder ends with one writer's whole set."""
    import threading

    from shoulder_drake._outputs import atomic_outputs

    barrier = threading.Barrier(2)

    def writer(tag: str) -> None:
        with atomic_outputs(tmp_path / "D") as tmp:
            (tmp / "a.txt").write_text(tag)
            barrier.wait()
            (tmp / "b.txt").write_text(tag)

    for _ in range(20):
        ts = [threading.Thread(target=writer, args=(t,)) for t in ("one", "two")]
        for t in ts:
            t.start()
        for t in ts:
            t.join()
        a, b = ((tmp_path / "D" / n).read_text() for n in ("a.txt", "b.txt"))
        assert a == b
        assert not [p for p in (tmp_path / "D").iterdir() if p.name.endswith(".partial")]


def test_a_failed_write_leaves_the_folder_as_it_was(tmp_path):
    from shoulder_drake._outputs import atomic_outputs

    out = tmp_path / "D"
    with atomic_outputs(out) as tmp:
        (tmp / "a.txt").write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_outputs(out) as tmp:
            (tmp / "a.txt").write_text("new")
            raise RuntimeError("figure failed")
    assert (out / "a.txt").read_text() == "old"
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["a.txt"]
