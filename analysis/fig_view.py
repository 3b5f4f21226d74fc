"""3-D view of the integrated model at 45 deg scapular-plane elevation (Meshcat, headless Chromium).

Runs ``shoulder_drake.studies.scene``: ASFE forces with the contact model's
stability limits, the head's static equilibrium, then the Meshcat scene
(bones, muscle tubes coloured and sized by F/Fmax, contact pressure on the
glenoid cartilage and labrum, the joint reaction as a black bar) rendered
by headless Chromium.  Needs Chromium (Debian package ``chromium``).
Outputs ``view_45deg.png``.
"""

from __future__ import annotations

import numpy as np

import shoulder_drake as sd
from _plotting import parser
from shoulder_drake.studies.scene import screenshot, show, solve_pose


def main() -> None:
    ap = parser(__doc__)
    ap.add_argument("--elevation-deg", type=float, default=45.0)
    args = ap.parse_args()
    scene = solve_pose(sd.load_anatomy(), float(np.radians(args.elevation_deg)))
    mc = show(scene, port=0)
    png = screenshot(mc.web_url(), args.out / f"view_{args.elevation_deg:g}deg.png")
    r = scene.row
    print(f"{png}: reaction {r.joint_reaction_N:.0f} N, head {r.translation_superior_mm:+.2f} mm superior, "
          f"{r.translation_anterior_mm:+.2f} mm anterior, peak pressure {r.peak_pressure_MPa:.1f} MPa")


if __name__ == "__main__":
    main()
