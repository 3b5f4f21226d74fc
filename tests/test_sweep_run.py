"""Sweeps that run: the dataset, serial against a 2-process LocalCluster, resume, and the stability map.

One 20-case spec (5 poses x 2 what-ifs x 2 hand loads, sum-stress2) is run
serially once per session; the other runs are compared with it column by
column (all but ``time_*``): a case's numbers must not depend on where, in
which grouping or in which run it was computed.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pd = pytest.importorskip("pandas")
pytest.importorskip("pyarrow")
pytest.importorskip("distributed")

import shoulder_drake as sd  # noqa: E402
from shoulder_drake.studies import load_results  # noqa: E402
from shoulder_drake.studies.results import StudyRow  # noqa: E402
from shoulder_drake.studies.sweep import Sweep, compare_frames, run_sweep, subset  # noqa: E402
from shoulder_drake.studies.sweep_run import group_tasks  # noqa: E402

SPEC = """\
name = "test sweep"
[poses]
list_deg = [[0, 30, 0], [0, 60, 0], [45, 45, 0], [90, 60, 10], [30, 90, -10]]
[loads]
hand_load_N = [0, 5]
[methods]
names = ["sum-stress2"]
[[what_ifs]]
name = "intact"
[[what_ifs]]
name = "supraspinatus_tear"
disable = ["SSP1", "SSP2"]
"""


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("sweep") / "spec.toml"
    p.write_text(SPEC, encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def sweep(spec_file) -> Sweep:
    return Sweep.from_toml(spec_file)


@pytest.fixture(scope="module")
def serial(sweep, tmp_path_factory, anatomy):
    out = tmp_path_factory.mktemp("serial")
    run = run_sweep(sweep, out, scheduler="serial", progress=False)
    return run, load_results(out)


def test_dataset_has_every_factor_and_every_study_output(sweep, serial, anatomy):
    run, df = serial
    assert sweep.n_cases == 20 and run.n_computed == 20 and run.n_skipped == 0 and run.n_groups_run == 5
    assert df["case_id"].tolist() == list(range(20))
    names = {f.name for f in dataclasses.fields(StudyRow)} - {"forces_N"}
    assert names <= set(df.columns), names - set(df.columns)
    assert {f"force_{i}_N" for i in anatomy.muscle_ids} <= set(df.columns)
    for c in ("plane_of_elevation_rad", "elevation_rad", "axial_rotation_rad", "what_if", "disable", "hand_load_N",
              "method", "stability", "articular_labrum", "case_status", "wrapping_status", "shoulder_drake_version",
              "anatomy_id"):
        assert c in df.columns, c
    assert (df.case_status == "done").all() and (df.shoulder_drake_version == sd.__version__).all()
    assert (df.anatomy_id == anatomy.identifier).all()
    torn = df[df.what_if == "supraspinatus_tear"]
    assert len(torn) == 10 and (torn.force_SSP1_N == 0).all() and (torn.force_SSP2_N == 0).all()
    assert (df[df.what_if == "intact"].force_SSP1_N > 0).any()


def test_rows_balance_the_load(sweep, serial, anatomy):
    """Physical identity: every solved row's forces balance its external moment (0.1 %)."""
    from shoulder_drake.forces import ForceProblem
    from shoulder_drake.studies.sweep_run import _paths

    _, df = serial
    solved = [r for r in df.itertuples() if r.force_status == "solved"]
    assert len(solved) >= 15
    cases = {c.case_id: c for c in sweep.cases()}
    for r in solved:
        c = cases[r.case_id]
        prob = ForceProblem.from_paths(anatomy, _paths(c.anatomy, c.pose, c.what_if.articular), c.load.load_at(c.pose),
                                       disable=c.what_if.disable)
        F = np.array([getattr(r, f"force_{i}_N") for i in anatomy.muscle_ids])
        assert np.linalg.norm(prob.residual(F)) <= 1e-3 * np.linalg.norm(prob.external_moment_Nm) + 1e-6
        np.testing.assert_allclose(np.linalg.norm(prob.joint_reaction_J_N(F)), r.joint_reaction_N, rtol=1e-9)


def test_sweep_row_equals_the_elevation_study_at_a_scapular_plane_pose(anatomy, tmp_path):
    """At plane 0 / axial 0 the sweep and elevation_study solve the same case: every column agrees."""
    sw = Sweep.from_dict({"poses": {"elevation_deg": [30]}, "methods": {"names": ["sum-stress2"]}})
    run_sweep(sw, tmp_path / "one", scheduler="serial", progress=False)
    row = load_results(tmp_path / "one").iloc[0]
    st = sd.elevation_study(anatomy, [np.radians(30)], "sum-stress2", processes=1)
    ref = dataclasses.asdict(st.rows[0])
    forces = ref.pop("forces_N")
    for k, v in ref.items():
        if k.startswith("time_"):
            continue
        if isinstance(v, float) and np.isnan(v):
            assert np.isnan(row[k]), k
        else:
            assert row[k] == v, (k, row[k], v)
    assert [row[f"force_{i}_N"] for i in anatomy.muscle_ids] == list(forces)


def test_resume_computes_only_what_is_left(sweep, serial, tmp_path):
    out = tmp_path / "resumed"
    first = run_sweep(sweep, out, scheduler="serial", groups=[3], progress=False)  # "killed" after 1 task
    assert first.n_computed == 4 and len(load_results(out)) == 4
    second = run_sweep(sweep, out, scheduler="serial", groups=[0, 3], progress=False)
    assert (second.n_skipped, second.n_computed, second.n_groups_run) == (4, 4, 1)
    ref = serial[1][serial[1].group.isin([0, 3])]
    assert compare_frames(load_results(out), ref) == []
    again = run_sweep(sweep, out, scheduler="serial", groups=[0, 3], progress=False)
    assert again.n_computed == 0 and again.n_skipped == 8


def test_damaged_part_is_recomputed_and_other_specs_are_refused(sweep, serial, tmp_path):
    out = tmp_path / "damaged"
    run_sweep(sweep, out, scheduler="serial", groups=[1], progress=False)
    part = next((out / "parts").glob("part-*.parquet"))
    part.write_bytes(part.read_bytes()[:100])  # torn write
    (out / "parts" / ".part-000004.parquet.x.parquet").write_bytes(b"left by a killed writer")
    r = run_sweep(sweep, out, scheduler="serial", groups=[1], progress=False)
    assert r.n_skipped == 0 and r.n_computed == 4
    assert not list((out / "parts").glob(".part-*"))
    assert compare_frames(load_results(out), serial[1][serial[1].group == 1]) == []
    other = Sweep.from_dict({"poses": {"elevation_deg": [30]}})
    with pytest.raises(sd.InputError, match="results of another sweep"):
        run_sweep(other, out, scheduler="serial")


def test_subset_in_groups_of_one_matches(sweep, serial):
    ids = [3, 10, 17]
    assert compare_frames(subset(sweep, ids), serial[1][serial[1].case_id.isin(ids)]) == []


def test_local_cluster_two_processes_matches_serial(sweep, serial, tmp_path):
    """The CI test of the engine: a 2-process LocalCluster runs the 20-case spec; the dataset equals serial."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        run = run_sweep(sweep, tmp_path / "dask", scheduler=client, progress=False)
        pids = set(client.run(os.getpid).values())
    assert run.workers == 2 and len(pids) == 2 and os.getpid() not in pids
    df = load_results(tmp_path / "dask")
    assert len(df) == 20 and set(df.group) == set(range(5))
    assert compare_frames(df, serial[1]) == []


def test_two_runs_into_one_folder_do_not_mix(sweep, tmp_path):
    from shoulder_drake.studies.sweep_store import prepare, run_lock

    out = tmp_path / "locked"
    out.mkdir()
    prepare(out, sweep)
    with run_lock(out):
        with pytest.raises(sd.InputError, match="another sweep is writing"):
            run_sweep(sweep, out, scheduler="serial")


@pytest.mark.slow  # ~20 s idle; the README's stability-map example exercises the same path in the default run
def test_stability_map_brackets_the_capacity(anatomy):
    """Each capacity is feasible and the first infeasible magnitude probed is not (tol 4 N); a torn
    supraspinatus never holds more than the intact cuff (its feasible forces are a subset)."""
    from shoulder_drake.studies.stability_map import _feasible, stability_map
    from shoulder_drake.studies.sweep_run import _contact, _paths
    from shoulder_drake.studies.sweep_spec import AnatomySpec, WhatIf, sphere_directions

    dirs = sphere_directions(26)[[4, 12, 21]]  # -z (gravity), +x, +y in T
    w = (WhatIf(), WhatIf(name="tear", disable=("SSP1", "SSP2")))
    pose = sd.Pose.from_degrees(0, 30, 0)
    m = stability_map([pose], what_ifs=w, methods=("sum-stress2",), directions_T=dirs, max_load_N=40.0, tol_N=4.0,
                      scheduler="serial", progress=False)
    df = m.frame
    assert len(df) == 6 and set(df.status) <= {"bracketed", "above_max", "unstable_unloaded"}
    spec = AnatomySpec()
    ctx, paths = _contact(spec, sd.ArticularParameters()), _paths(spec, pose, sd.ArticularParameters())
    for r in df[df.status == "bracketed"].itertuples():
        u = (r.direction_T_x, r.direction_T_y, r.direction_T_z)
        wi = w[0] if r.what_if == "intact" else w[1]
        assert r.first_infeasible_N - r.capacity_N <= 4.0
        assert _feasible(ctx, anatomy, paths, pose, wi, "sum-stress2", u, r.capacity_N, 0.95)[0]
        assert not _feasible(ctx, anatomy, paths, pose, wi, "sum-stress2", u, r.first_infeasible_N, 0.95)[0]
    piv = df.pivot_table(index=["direction_T_x", "direction_T_y", "direction_T_z"], columns="what_if",
                         values="capacity_N")
    assert (piv["tear"] <= piv["intact"] + 4.0).all()
    weak = m.weakest()
    assert len(weak) == 2 and (weak.capacity_N <= df.groupby("what_if").capacity_N.min().max()).all()


@pytest.mark.slow
def test_killed_cli_run_resumes_to_the_same_dataset(spec_file, serial, tmp_path):
    """SIGKILL the CLI (client and workers) once some parts are on disk, rerun: only the rest is computed."""
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "shoulder_drake.cli", "sweep", str(spec_file), "--out", str(out), "--workers", "2",
           "-q"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.time()
    while time.time() - t0 < 600 and proc.poll() is None:
        if len(list((out / "parts").glob("part-*.parquet")) if (out / "parts").is_dir() else []) >= 2:
            break
        time.sleep(0.2)
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = len(load_results(out))
    assert 0 < before < 20
    r = subprocess.run(cmd[:-1] + ["--json"], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    import json

    rep = json.loads(r.stdout)
    assert rep["n_skipped"] == before and rep["n_computed"] == 20 - before
    assert compare_frames(load_results(out), serial[1]) == []


def test_groups_of_the_test_spec(sweep):
    assert [len(g.cases) for g in group_tasks(sweep)] == [4] * 5
