"""Figures of the elevation study (thesis Figs. 36-40), each with the reference data the collection has.

Reference statements are read from the packaged copies of the reference
tables (``shoulder_drake/data/reference``) by row id and printed with their
citation on the figure; where the collection has no data for a figure,
the figure says so.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._checks import positive_int
from ..errors import InputError
from ..resources import reference_rows, short_citation
from .results import ElevationStudy, stress_and_activation_coincide

#: Segment groups of the thesis's muscle panels.
GROUPS = {
    "supraspinatus": ("SSP1", "SSP2"), "subscapularis": ("SSC1", "SSC2", "SSC3"),
    "infraspinatus": ("ISP1", "ISP2", "ISP3"), "teres minor": ("TMIN1", "TMIN2"),
    "anterior deltoid": ("DEL1",), "middle deltoid": ("DEL2", "DEL3", "DEL4"),
    "posterior deltoid": ("DEL5", "DEL6"),
    "adductors (TMAJ, LAT, PEC)": ("TMAJ", "LAT1", "LAT2", "LAT3", "PEC1", "PEC2", "PEC3"),
    "biceps, coracobrachialis, triceps": ("BICL", "BICS", "COR", "TRI"),
}

#: T4 rows on each group's elevation moment arm: (row id, sign the row states: +1 abducts, -1 adducts, 0 ranking).
MOMENT_ARM_REFS = {
    "supraspinatus": [("T4-016", 0)], "subscapularis": [("T4-003", +1), ("T4-010", 0)],
    "infraspinatus": [("T4-004", +1)], "anterior deltoid": [("T4-001", +1)],
    "middle deltoid": [("T4-002", +1), ("T4-013", 0)], "posterior deltoid": [("T4-005", -1)],
    "adductors (TMAJ, LAT, PEC)": [("T4-008", -1)],
}

#: T4 rows giving a moment-arm value (mm) for a group: drawn as a dotted line.
MOMENT_ARM_VALUES = {"anterior deltoid": ("T4-024",), "posterior deltoid": ("T4-025",),
                     "biceps, coracobrachialis, triceps": ("T4-026",)}

#: T6 rows on each group's activity in scapular-plane elevation, and whether
#: the row reports the muscle active from the start of the motion.
EMG_REFS = {
    "supraspinatus": [("T6-001", True), ("T6-004", True)], "middle deltoid": [("T6-003", True), ("T6-004", True)],
    "subscapularis": [("T6-009", True), ("T6-008", True)], "infraspinatus": [("T6-008", True)],
    "anterior deltoid": [("T6-009", True)], "posterior deltoid": [("T6-009", True)],
}

#: A group counts as "on" when its force exceeds this fraction of its summed Fmax.
ON_FRACTION = 0.02

BERGMANN = ("Bergmann et al. 2011, in vivo (instrumented implants): peak over patients, up to 238 % BW in\n"
            "straight-arm flexion/abduction with hand weights in some trials, still rising above 90 deg")
#: Why the in vivo peak is no like-for-like reference for the unloaded arm.
BERGMANN_UNLOADED = ("not like-for-like: a peak over loaded trials; the arm here holds nothing "
                     "(compare the --hand-load-N 20 run)")


def _ref_text(rows: dict, ids, width: int = 62) -> str:
    """The rows ``ids`` of a reference table (from :func:`reference_rows`) as wrapped lines with citations."""
    import textwrap

    def value(r: dict) -> str:
        u = r.get("units", "")
        return r["value"] if u in ("", "qualitative", "sign") else f"{r['value']} {u}"

    return "\n".join(textwrap.fill(f"{rows[i]['item']}: {value(rows[i])} ({short_citation(rows[i])}, {i})", width)
                     for i in ids)


def _note(ax, x: float, y: float, text: str, va: str) -> None:
    """Reference text inside a panel, kept out of the layout so long citations do not squash the axes."""
    t = ax.text(x, y, text, transform=ax.transAxes, fontsize=5.5, va=va, clip_on=True,
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.75))
    t.set_in_layout(False)


#: The figures, in the order they are written.
FIGURES = ("fig36_moment_arms.png", "fig37_muscle_forces.png", "fig38_joint_reaction.png", "fig39_translations.png",
           "fig40_rc_supplement.png")
#: How the figures are shared out over two processes, by their drawing times (session 17, main job, one
#: process: Fig. 36 0.60 s, Fig. 37 0.48 s, Figs. 38-40 0.11, 0.31, 0.07 s): 0.78 s and 0.79 s (session
#: 13's shares, Figs. 36 + 40 and 37-39, were 0.67 s and 0.90 s by then).
_SHARES = ((FIGURES[0], FIGURES[2], FIGURES[4]), (FIGURES[1], FIGURES[3]))
#: Fixed margins (figure fractions): what ``tight_layout`` found for the main job, padded by about
#: 1 % for longer tick labels.  ``tight_layout`` measured every tick label and title once more
#: and left a layout placeholder that made ``savefig`` draw the figure twice: half the drawing time.
_MARGINS = {
    "fig36_moment_arms.png": dict(left=0.06, right=0.99, bottom=0.06, top=0.935, wspace=0.2, hspace=0.16),
    "fig37_muscle_forces.png": dict(left=0.066, right=0.99, bottom=0.06, top=0.915, wspace=0.22, hspace=0.16),
    "fig38_joint_reaction.png": dict(left=0.1, right=0.98, bottom=0.115, top=0.93),
    "fig39_translations.png": dict(left=0.08, right=0.985, bottom=0.12, top=0.865, wspace=0.18),
    "fig40_rc_supplement.png": dict(left=0.075, right=0.98, bottom=0.115, top=0.89),
}
#: Titles at a fixed height above their axes (no tick labels on top): matplotlib's automatic title
#: placement measured every axis's ticks again at each draw (a quarter of Fig. 36's time).
_TITLE_Y = 1.0


def write_figures(study: ElevationStudy, out: Path, *, processes: int = 1,
                  names: tuple[str, ...] = FIGURES) -> list[Path]:
    """PNG figures into ``out``; one curve per method, failed equilibria marked with crosses.

    Parameters
    ----------
    study : ElevationStudy
    out : folder
    processes : int >= 1
        2 or more draws the figures in two worker processes (the same files: drawing is
        deterministic); 1 draws them here
    names : which of :data:`FIGURES` to draw

    Returns
    -------
    list of Path, in the order of :data:`FIGURES`
    """
    processes = positive_int("processes", processes)
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        raise InputError(f"names must be among {list(FIGURES)}, given {unknown}.")
    if processes > 1 and len(names) > 1:
        from dataclasses import replace

        from .._pool import map_jobs

        # Only what the figures read travels to the workers (no contact plant, paths or solutions).
        light = replace(study, paths=(), solutions=(), equilibria=(), contact_plant=None)
        shares = [tuple(n for n in share if n in names) for share in _SHARES]
        done = map_jobs(_draw, [sh for sh in shares if sh], state=(light, Path(out)), processes=2)
        drawn = {p.name: p for group in done for p in group}
        return [drawn[n] for n in FIGURES if n in drawn]
    return _write(study, Path(out), names)


def _draw(state, names):
    study, out = state
    return _write(study, out, names)


def _write(study: ElevationStudy, out: Path, names: tuple[str, ...]) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    methods = list(dict.fromkeys(r.method for r in study.rows))
    what_if = _what_if_label(study.parameters)
    t4, t6 = reference_rows("T4_moment_arms"), reference_rows("T6_EMG_activity")
    paths = []

    def save(fig, name: str) -> None:
        fig.subplots_adjust(**_MARGINS[name])
        paths.append(out / name)
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)

    # Fig. 36: elevation moment arms by group, with the published signs.
    if study.moment_arms_m is not None and FIGURES[0] in names:
        elev = np.array(study.parameters.get("elevations_deg", []))
        fig, axes = plt.subplots(3, 3, figsize=(14, 10), sharex=True)
        for ax, (title, segs) in zip(axes.ravel(), GROUPS.items()):
            for s_ in segs:
                ax.plot(elev, study.moment_arms_m[:, study.ids.index(s_), 0] * 1e3, "-o", ms=3, lw=1, label=s_)
            ax.axhline(0, color="0.6", lw=0.6)
            refs = MOMENT_ARM_REFS.get(title, [])
            for _, sign in refs:
                if sign:
                    lo, hi = ax.get_ylim()
                    ax.axhspan(0, hi if sign > 0 else lo, color="0.85", zorder=0)
                    ax.set_ylim(lo, hi)
            values = MOMENT_ARM_VALUES.get(title, ())
            for rid in values:
                ax.axhline(float(t4[rid]["value"]), color="k", ls=":", lw=1)
            ids = [r for r, _ in refs] + list(values)
            _note(ax, 0.02, 0.02, _ref_text(t4, ids) + ("\n(dotted: the value; single constant, "
                  "indicative only)" if values else "") if ids else
                  "no elevation moment-arm data in the reference collection", "bottom")
            ax.set_title(title, fontsize=9, y=_TITLE_Y)
            ax.set_ylabel("moment arm (mm, + abducts)", fontsize=8)
            ax.legend(fontsize=6, loc="upper right")
        for ax in axes[-1]:
            ax.set_xlabel("GH elevation (deg)")
        fig.suptitle("Elevation moment arms through the study (thesis Fig. 36). Grey: the sign the reference "
                     "reports (T4: Liu et al. 1997, Kuechle et al. 1997, Hik & Ackland 2019); dotted: Holzbaur et al. "
                     "2005 constants" + what_if, fontsize=9)
        save(fig, "fig36_moment_arms.png")

    # Fig. 37: forces by group, with predicted on/off against the EMG pattern.
    if FIGURES[1] in names:
        fmax = np.asarray(study.fmax_N, float)
        fig, axes = plt.subplots(3, 3, figsize=(14, 10), sharex=True)
        for ax, (title, segs) in zip(axes.ravel(), GROUPS.items()):
            idx = [study.ids.index(s_) for s_ in segs]
            cap = float(sum(fmax[i] for i in idx))
            top = 0.0
            for m in methods:
                rows = study.method_rows(m)
                f = np.array([sum(r.forces_N[i] for i in idx) for r in rows])
                ax.plot([r.elevation_deg for r in rows], f, "-o", ms=3, label=m)
                top = max(top, float(f.max(initial=0.0)))
            top = max(top, 1.0)
            e = np.array([r.elevation_deg for r in study.method_rows(methods[0])])
            step = float(np.min(np.diff(e))) if len(e) > 1 else 10.0
            bar = 0.05 * top
            for j, m in enumerate(methods):  # predicted "on" bars under the curves, one row per method
                rows = study.method_rows(m)
                on = [sum(r.forces_N[i] for i in idx) > ON_FRACTION * cap for r in rows]
                starts = [ek - step / 2 for ek, ok in zip(e, on) if ok]
                if starts:  # one collection per method: drawing hundreds of tiny lines was most of the figure's time
                    ax.hlines(np.full(len(starts), -(j + 1.5) * bar), starts, np.add(starts, step), color=f"C{j}",
                              lw=3, capstyle="butt")
            refs = EMG_REFS.get(title, [])
            y_ref = -(len(methods) + 2) * bar
            if any(active for _, active in refs):
                ax.plot([e[0] - step / 2, e[-1] + step / 2], [y_ref, y_ref], color="0.3", lw=5,
                        solid_capstyle="butt")
                ax.text(e[0], y_ref - bar, "EMG: active (reference)", fontsize=6, va="top")
            ax.set_ylim(y_ref - 3 * bar, 1.6 * top)  # head room for the reference text
            _note(ax, 0.02, 0.98, _ref_text(t6, [r for r, _ in refs]) if refs else
                  "no EMG data for this group in the reference collection", "top")
            ax.set_title(title, fontsize=9, y=_TITLE_Y)
            ax.set_ylabel("force (N)", fontsize=8)
        for ax in axes[-1]:
            ax.set_xlabel("GH elevation (deg)")
        axes[0, 0].legend(fontsize=7, loc="center left")
        fig.suptitle(f"Muscle forces through elevation (thesis Fig. 37). Bars: predicted on (> "
                     f"{100 * ON_FRACTION:g} % of the group's Fmax) per method; dark bar: active in the EMG "
                     "references (T6).\n"
                     + _coincide_note(study) + what_if, fontsize=9)
        save(fig, "fig37_muscle_forces.png")

    # Fig. 38: joint reaction in body weights, with the in vivo reference.
    if FIGURES[2] in names:
        fig, ax = plt.subplots(figsize=(8, 5))
        for m in methods:
            rows = study.method_rows(m)
            ax.plot([r.elevation_deg for r in rows], [100 * r.joint_reaction_bw for r in rows], "-o", label=m)
        loaded = float(study.parameters.get("hand_load_N", 0.0) or 0.0) > 0
        ax.axhline(238, color="k" if loaded else "0.6", ls="--", lw=1)
        ax.text(0.01, 238, BERGMANN + ("" if loaded else "\n" + BERGMANN_UNLOADED), fontsize=6.5, va="bottom",
                color="k" if loaded else "0.35", transform=ax.get_yaxis_transform())
        top = max([100 * r.joint_reaction_bw for r in study.rows if np.isfinite(r.joint_reaction_bw)], default=0.0)
        ax.set_ylim(0, max(290.0, 1.1 * top))
        ax.set_xlabel("GH elevation (deg)")
        ax.set_ylabel(f"joint reaction (% body weight, {study.parameters.get('body_mass_kg', 0):g} kg)")
        ax.set_title("Glenohumeral joint reaction (thesis Fig. 38). " + _coincide_note(study) + what_if, fontsize=8,
                     y=_TITLE_Y)
        ax.legend(fontsize=8, loc="lower right")
        save(fig, "fig38_joint_reaction.png")

    # Fig. 39: head translations.
    if FIGURES[3] in names:
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
        for m in methods:
            rows = study.method_rows(m)
            e = np.array([r.elevation_deg for r in rows])
            ok = np.array([r.equilibrium_status == "converged" for r in rows])
            for ax, key in zip(axes, ("translation_superior_mm", "translation_anterior_mm")):
                v = np.array([getattr(r, key) for r in rows])
                line, = ax.plot(e[ok], v[ok], "-o", label=m)
                ax.plot(e[~ok], v[~ok], "x", color=line.get_color(), ms=9)
        for ax, t in zip(axes, ("superior (+) / inferior (-)", "anterior (+) / posterior (-)")):
            ax.axhspan(-1, 1, color="0.9", zorder=0)
            ax.axhline(0, color="0.6", lw=0.6)
            ax.set_xlabel("GH elevation (deg)")
            ax.set_ylabel("head-centre translation from the unloaded seat (mm)")
            ax.set_title(f"{t}; x = no seat (dislocated)", fontsize=9, y=_TITLE_Y)
        axes[0].legend(fontsize=8)
        fig.suptitle("Humeral head translations (thesis Fig. 39). No translation data in the reference collection; "
                     "grey band: +-1 mm, the range the thesis reports" + what_if, fontsize=9)
        save(fig, "fig39_translations.png")

    # Fig. 40: supplementary cuff activity (ASFE only).
    if FIGURES[4] in names:
        fig, ax = plt.subplots(figsize=(8, 5))
        if "asfe" in methods:
            rows = study.method_rows("asfe")
            ax.plot([r.elevation_deg for r in rows], [100 * r.rc_supplement_fraction for r in rows], "-o", label="asfe")
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "ASFE was not among the methods", transform=ax.transAxes, ha="center")
        ax.axvspan(30, 50, color="0.9", zorder=0)
        ax.text(40, 0.98, "thesis: supplement\nneeded 30-50 deg", ha="center", va="top", fontsize=7,
                transform=ax.get_xaxis_transform())
        ax.set_xlabel("GH elevation (deg)")
        ax.set_ylabel("rotator-cuff ground level (% Fmax)")
        ax.set_title("Supplementary rotator-cuff activity for stability (thesis Fig. 40; ASFE only: the QPs enforce "
                     "the limit directly).\nNo such data in the reference collection" + what_if, fontsize=9, y=_TITLE_Y)
        save(fig, "fig40_rc_supplement.png")
    return paths


def _coincide_note(study: ElevationStudy) -> str:
    if stress_and_activation_coincide(study.rows):
        return ("sum-stress2 and sum-activation2 coincide (one curve under the other): Fmax is proportional to PCSA "
                "here, so F/PCSA and F/Fmax differ by a constant.")
    return ""


def _what_if_label(p: dict) -> str:
    bits = []
    if p.get("disable"):
        bits.append("disabled " + ",".join(p["disable"]))
    art = p.get("articular", {})
    if art and not art.get("labrum", True):
        bits.append("no labrum")
    if art and abs(art.get("version_rad", 0.0)) > 1e-12:
        bits.append(f"glenoid version {np.degrees(art['version_rad']):+.0f} deg")
    if p.get("hand_load_N"):
        bits.append(f"hand load {p['hand_load_N']:g} N")
    return ("\nWhat-if: " + "; ".join(bits)) if bits else ""


__all__ = ["write_figures", "GROUPS", "FIGURES"]
