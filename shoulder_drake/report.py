"""Plain-text reports of the CLI commands, printed from the results' ``to_dict()`` (or the results themselves).

Kept apart from :mod:`shoulder_drake.cli` so the CLI stays a thin layer of
argument parsing; the numbers come from the result types' ``to_dict``
schemas, the same ones ``--json`` prints.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def print_anatomy(rep: dict) -> None:
    reg, g = rep["registration"], rep["glenoid"]
    print(f"anatomy {rep['anatomy']} (shoulder_drake {rep['version']})")
    print(f"head centre (J) {np.round(np.array(rep['head_center_m']) * 1e3, 2).tolist()} mm, "
          f"radius {rep['head_radius_m'] * 1e3:.2f} mm; humerus length {rep['humerus_length_m'] * 1e3:.1f} mm")
    print(f"registration: scale {reg['scale']:.4f}, humerus RMS {reg['humerus_rms_m'] * 1e3:.2f} mm, "
          f"scapula RMS {reg['scapula_rms_m'] * 1e3:.2f} mm, long-axis tilt "
          f"{np.degrees(reg['humerus_axis_tilt_rad']):.2f} deg")
    print(f"glenoid: height {g['height_m'] * 1e3:.1f} mm, width {g['width_m'] * 1e3:.1f} mm, normal "
          f"{np.round(g['normal'], 3).tolist()}, version {np.degrees(g['version_rad']):+.1f} deg, inclination "
          f"{np.degrees(g['inclination_rad']):+.1f} deg; bony glenoid {g['mesh_offset_m'] * 1e3:.1f} mm from the "
          f"head centre, articular centre {np.round(np.array(g['center_m']) * 1e3, 1).tolist()} mm")
    if reg.get("gate_skipped"):
        for p in reg["problems"]:
            print(f"warning (registration gate skipped): {p}")
    print()
    print(f"{'id':6} {'group':12} {'PCSA mm2':>8} {'Fmax N':>7}  {'insertion (H) mm':>22} {'on':8} "
          f"{'origin (J) mm':>24} {'on':9} {'snap mm':>7}")
    for m in rep["muscles"]:
        ins = " ".join(f"{v * 1e3:7.1f}" for v in m["insertion_m"])
        org = " ".join(f"{v * 1e3:7.1f}" for v in m["origin_m"])
        print(f"{m['id']:6} {m['group']:12} {m['pcsa_m2'] * 1e6:8.0f} {m['fmax_N']:7.0f}  {ins} "
              f"{m['insertion_body']:8} {org} {m['origin_body']:9} {m['snap_distance_m'] * 1e3:7.2f}")
    print()
    warped = reg.get("scapula_warp_max_m", 0.0) > 0
    if warped:
        print(f"scapula warped onto the table's origins and the articular glenoid: largest displacement "
              f"{reg['scapula_warp_max_m'] * 1e3:.1f} mm, smallest Jacobian {reg['scapula_warp_min_jacobian']:.2f}")
    snaps = rep.get("snaps_over_3mm", [])
    print(f"snaps over 3 mm: {len(snaps) or 'none'}")
    for n in snaps:
        print(f"  {n['id']:6} {n['attachment']:9} {n['distance_m'] * 1e3:5.2f} mm: {n['note']}")
    print()
    print("registration residuals (table point to bone surface, rigid fit" + (", before the warp" if warped else "")
          + "):")
    for r in reg["points"]:
        print(f"  {r['id']:6} {r['kind']:9} {r['body']:8} {r['distance_m'] * 1e3:6.2f} mm")


def print_paths(rep: dict) -> None:
    pd = rep["pose_deg"]
    print(f"muscle paths at plane {pd['plane_of_elevation']:g} deg, elevation {pd['elevation']:g} deg, axial "
          f"{pd['axial_rotation']:g} deg ({rep['anatomy']}); moment arms in mm on (elevation, plane, axial)")
    print(f"{'id':6} {'length mm':>9} {'MA elev':>8} {'MA plane':>8} {'MA axial':>8}  {'line of action':>22}  "
          f"{'touches':16} {'clear mm':>8} status")
    for s in rep["segments"]:
        ma = s["moment_arm_m"]
        loa = " ".join(f"{v:+.3f}" for v in s["line_of_action"])
        print(f"{s['id']:6} {s['length_m'] * 1e3:9.2f} {ma['elevation'] * 1e3:8.2f} "
              f"{ma['plane_of_elevation'] * 1e3:8.2f} {ma['axial_rotation'] * 1e3:8.2f}  {loa:>22}  "
              f"{','.join(s['contact_bodies']) or '-':16} {s['min_clearance_m'] * 1e3:8.3f} {s['status']}")
    for wmsg in rep["warnings"]:
        print(f"warning: {wmsg}")
    print(f"wall time {rep['wall_time_s']:.3f} s")


def _num(v, fmt: str) -> str:
    return "n/a" if v is None else format(v, fmt)


def print_forces(rep: dict) -> None:
    pd, jr = rep["pose_deg"], rep["joint_reaction_N"]
    print(f"{rep['method']} ({rep['stability_requested']} stability) at plane {pd['plane_of_elevation']:g}, "
          f"elevation {pd['elevation']:g}, axial {pd['axial_rotation']:g} deg; load: {rep['load']}")
    stable = {True: "stable", False: "UNSTABLE", None: "not judged"}[rep["stable"]]
    print(f"status {rep['status']}; joint reaction {rep['joint_reaction_magnitude_N']:.1f} N (compression "
          f"{_num(jr['compression'], '.1f')} N, superior {_num(jr['superior_shear'], '+.1f')} N, anterior "
          f"{_num(jr['anterior_shear'], '+.1f')} N); stability ratio {_num(rep['stability_ratio'], '.3f')} "
          f"(limit {_num(rep['stability_limit'], '.3f')}, {stable}); cuff supplement "
          f"{100 * rep['rotator_cuff_supplement_fraction']:.1f} %")
    for mid, f in sorted(rep["forces_N"].items(), key=lambda kv: -kv[1]):
        if f > 0.05:
            print(f"  {mid:6} {f:8.1f} N")
    print(f"residual moment {np.linalg.norm(rep['residual_moment_Nm']):.2e} N m; wall time {rep['wall_time_s']:.3f} s")


def print_equilibrium(rep: dict) -> None:
    tr = rep["translation_mm"]
    print(f"equilibrium ({rep['status']}) under {rep['force_method']} forces ({rep['force_status']}), "
          f"load {rep['load']}:")
    print(f"  head translation superior {_num(tr['superior'], '+.3f')} mm, anterior {_num(tr['anterior'], '+.3f')} "
          f"mm, lateral {_num(tr['lateral'], '+.3f')} mm")
    print(f"  contact force {_num(rep['contact_force_N'], '.1f')} N over {_num(rep['contact_area_mm2'], '.1f')} mm2, "
          f"mean {_num(rep['mean_pressure_MPa'], '.2f')} MPa, peak {_num(rep['peak_pressure_MPa'], '.2f')} MPa; "
          f"residual {_num(rep['residual_N'], '.3f')} N")
    print(f"wall time {rep['wall_time_s']:.3f} s")


def print_stability_ratios(rep: dict) -> None:
    print(f"stability ratios ({rep['method']}, {rep['compression_N']:g} N compression, labrum "
          f"{'on' if rep['labrum'] else 'off'}):")
    for name, v in rep["directions"].items():
        print(f"  {name:17} {_num(v, '.3f')}")
    print(f"wall time {rep['wall_time_s']:.2f} s")


def print_elevation(st, files: list[Path], out: Path) -> None:
    print(f"{'method':16} {'elev':>5} {'reaction N':>10} {'%BW':>5} {'SR':>5} {'limit':>5} {'RC %':>5} "
          f"{'sup mm':>7} {'ant mm':>7} equilibrium")
    for r in st.rows:
        print(f"{r.method:16} {r.elevation_deg:5.0f} {r.joint_reaction_N:10.1f} {100 * r.joint_reaction_bw:5.0f} "
              f"{r.stability_ratio:5.2f} {r.stability_limit:5.2f} {100 * r.rc_supplement_fraction:5.1f} "
              f"{r.translation_superior_mm:7.3f} {r.translation_anterior_mm:7.3f} {r.equilibrium_status}")
    t = st.timings_s
    print(f"wrote {len(files)} files to {out}; study {t['total']:.1f} s (contact model {t['contact_build']:.1f}, "
          f"stability table {t['stability_table']:.1f}, wrapping {t['wrapping']:.1f}, forces {t['forces']:.1f}, "
          f"equilibrium {t['equilibrium']:.1f})")


__all__ = ["print_anatomy", "print_paths", "print_forces", "print_equilibrium",
           "print_stability_ratios", "print_elevation"]
