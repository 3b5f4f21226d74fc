"""3-D view of the integrated model: the 0-120 deg scapular-plane study, opened at 40 deg (Meshcat, headless Chromium).

Runs ``shoulder_drake.studies.scene``: forces of ``--method`` (default ASFE)
with the contact model's stability limits, the head's static equilibrium at
each pose, then the page of ``shoulder-drake view``: bones (humerus
translucent), thorax and clavicle for context, muscle tubes coloured and
sized by F/Fmax with identity markers, contact pressure on an adaptive scale
with the glenoid-face inset, the joint reaction as a black bar, the legend
and the elevation slider; rendered by headless Chromium.  Needs Chromium
(Debian package ``chromium``).  Outputs ``view_<elevation>deg.png``.
"""

from __future__ import annotations

import numpy as np

import shoulder_drake as sd
from _plotting import parser
from shoulder_drake.studies.scene import DEFAULT_VIEW_ELEVATIONS_RAD, screenshot, show, solve_scene


def main() -> None:
    ap = parser(__doc__)
    ap.add_argument("--elevation-deg", type=float, default=40.0, help="the pose shown (deg)")
    ap.add_argument("--method", default="asfe")
    args = ap.parse_args()
    scene = solve_scene(sd.load_anatomy(), DEFAULT_VIEW_ELEVATIONS_RAD, args.method,
                        start_rad=float(np.radians(args.elevation_deg)))
    view = show(scene, port=0)
    try:
        png = screenshot(view.serve_page(), args.out / f"view_{args.elevation_deg:g}deg.png", width=1400,
                         height=1000)
    finally:
        view.close()
    r = scene.row
    print(f"{png}: {r.method} at {r.elevation_deg:g} deg: reaction {r.joint_reaction_N:.0f} N, head "
          f"{r.translation_superior_mm:+.2f} mm superior, {r.translation_anterior_mm:+.2f} mm anterior, peak pressure "
          f"{r.peak_pressure_MPa:.1f} MPa (scale 0-{view.pressure_scale_Pa * 1e-6:g} MPa over the study)")


if __name__ == "__main__":
    main()
