"""The view's page: Meshcat framed full-window, with the legend as an HTML/SVG overlay.

Drake's Meshcat page has no text API, so the legend lives on a small page of
our own (served on localhost by :class:`LegendPage`, standard library only)
that frames the Meshcat page in an ``<iframe>`` and draws on top of it:

* colour bar "muscle force F / Fmax" 0-1 (the tubes' colours; grey = silent),
* colour bar "contact pressure (MPa)" 0 to the study's adaptive scale (viridis),
* the muscle key: each muscle's marker colour and name,
* what the black bar, the translucent humerus and the inset are,
* the shown pose's numbers (method, elevation, reaction in N and % BW, peak
  pressure, head translation, statuses), refreshed from ``/state.json``
  whenever the slider moves.
"""

from __future__ import annotations

import html
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np

from .._json import dumps
from .scene import INSET_SCALE, SLIDER, _rgb, muscle_rgb


def _hex(rgb) -> str:
    return "#%02x%02x%02x" % tuple(int(round(255 * float(c))) for c in rgb[:3])


def _bar(gid: str, colours: list[str], ticks: list[tuple[float, str]], title: str) -> str:
    """An SVG colour bar 220 px wide with tick labels under it."""
    stops = "".join(f'<stop offset="{k / (len(colours) - 1):.3f}" stop-color="{c}"/>' for k, c in enumerate(colours))
    tk = "".join(f'<line x1="{10 + 200 * x:.1f}" y1="34" x2="{10 + 200 * x:.1f}" y2="39" stroke="#333"/>'
                 f'<text x="{10 + 200 * x:.1f}" y="51" text-anchor="middle">{html.escape(t)}</text>'
                 for x, t in ticks)
    return (f'<svg width="230" height="56" class="bar"><defs><linearGradient id="{gid}">{stops}</linearGradient>'
            f'</defs><text x="10" y="12">{html.escape(title)}</text>'
            f'<rect x="10" y="17" width="200" height="17" fill="url(#{gid})" stroke="#333"/>{tk}</svg>')


def legend_html(view) -> str:
    """The page (see the module docstring) for a :class:`~.scene_draw.SceneView`."""
    scale_MPa = view.pressure_scale_Pa * 1e-6
    force = _bar("gF", [_hex(muscle_rgb(max(x, 1.1e-3))) for x in np.linspace(0, 1, 11)],
                 [(x, f"{x:g}") for x in (0.0, 0.25, 0.5, 0.75, 1.0)], "muscle force F / Fmax")
    press = _bar("gP", [_hex(c) for c in _rgb("viridis", np.linspace(0, 1, 11))],
                 [(x, f"{x * scale_MPa:.3g}") for x in (0.0, 0.25, 0.5, 0.75, 1.0)],
                 f"contact pressure (MPa), 0-{scale_MPa:g}")
    key = "".join(f'<span class="mk"><i style="background:{_hex(rgb)}"></i>{html.escape(name.replace("_", " "))}'
                  f'</span>' for name, _, rgb in view.key)
    # 127.0.0.1, not the "localhost" of Meshcat's own URL: headless Chromium loads a localhost frame's page
    # but its websocket never delivers the scene (the frame stayed an empty default viewer).
    mc = html.escape(f"http://127.0.0.1:{view.meshcat.port()}")
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>shoulder_drake view</title>
<style>
html, body {{ margin: 0; height: 100%; overflow: hidden; font: 12px sans-serif; }}
iframe {{ border: 0; width: 100%; height: 100%; position: absolute; left: 0; top: 0; }}
#legend {{ position: absolute; left: 8px; bottom: 8px; width: 262px; background: rgba(255,255,255,0.88);
          border: 1px solid #999; border-radius: 4px; padding: 6px 8px; pointer-events: none; }}
#legend h1 {{ font-size: 13px; margin: 0 0 4px 0; }} #legend p {{ margin: 3px 0; }}
.bar text {{ font: 11px sans-serif; }}
.mk {{ display: inline-block; margin: 1px 8px 1px 0; white-space: nowrap; }}
.mk i {{ display: inline-block; width: 9px; height: 9px; border-radius: 5px; margin-right: 3px;
         border: 1px solid #555; }}
#pose {{ font-weight: bold; }}
</style></head><body>
<iframe id="meshcat" src="{mc}"></iframe>
<div id="legend">
<h1>shoulder_drake: glenohumeral joint</h1>
<p id="pose">loading...</p>
<p id="numbers"></p>
{force}
<p>tube radius grows with &radic;(F/Fmax); grey tubes are silent</p>
{press}
<p><b>muscles</b> (marker at the middle segment):<br>{key}</p>
<p>black bar: joint reaction on the glenoid (1 mm per 20 N); humerus translucent so the contact
patch shows; upper right: glenoid face en face, &times;{INSET_SCALE:g}, with the same patch</p>
<p>elevation: slider &ldquo;{html.escape(SLIDER)}&rdquo; in the Controls panel (top right)</p>
</div>
<script>
function show(s) {{
  document.getElementById("pose").textContent =
    s.method + " at " + s.elevation_deg.toFixed(0) + "\\u00b0 scapular-plane elevation";
  const f = (x, d) => (x === null || x === undefined) ? "n/a" : x.toFixed(d);
  document.getElementById("numbers").textContent =
    "reaction " + f(s.joint_reaction_N, 0) + " N (" + f(s.joint_reaction_percent_bw, 0) + " % BW), peak " +
    f(s.peak_pressure_MPa, 1) + " MPa, head " + f(s.translation_superior_mm, 2) + " mm sup / " +
    f(s.translation_anterior_mm, 2) + " mm ant; forces " + s.force_status + ", head " + s.equilibrium_status +
    (s.stable ? "" : " (not stable)");
}}
async function poll() {{
  try {{ const r = await fetch("state.json", {{cache: "no-store"}}); show(await r.json()); }} catch (e) {{}}
  setTimeout(poll, 500);
}}
poll();
</script>
</body></html>
"""


class LegendPage:
    """The page server (a daemon thread on 127.0.0.1).  ``url``; :meth:`set_state`; :meth:`close`."""

    def __init__(self, view, port: int = 0):
        page = legend_html(view).encode("utf-8")
        self._state = b"{}"
        owner = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self):  # noqa: N802 (http.server's name)
                path = self.path.split("?")[0]
                if path in ("/", "/index.html"):
                    body, kind = page, "text/html; charset=utf-8"
                elif path == "/state.json":
                    body, kind = owner._state, "application/json"
                else:
                    self.send_error(404)
                    return
                self.send_response(200)
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args):  # quiet: the CLI prints what matters
                pass

        self._server = ThreadingHTTPServer(("127.0.0.1", int(port)), Handler)
        self._server.daemon_threads = True
        self._thread = threading.Thread(target=self._server.serve_forever, name="sd-view-page", daemon=True)
        self._thread.start()
        # 127.0.0.1, not "localhost": the server listens on IPv4 only, and a browser that tries ::1
        # first can stall on it (headless Chromium then never renders the page).
        self.url = f"http://127.0.0.1:{self._server.server_address[1]}/"

    def set_state(self, state: dict) -> None:
        self._state = dumps(state).encode("utf-8") if state else b"{}"

    def close(self) -> None:
        self._server.shutdown()
        self._server.server_close()




def print_view(view, page_url: str) -> None:
    """The CLI's text for ``shoulder-drake view``: the URLs, the shown pose, the key."""
    r = view.scene.row
    print(f"view: {page_url}", flush=True)
    print(f"meshcat: {view.meshcat.web_url()}", flush=True)
    print(f"{r.method} at {r.elevation_deg:g} deg elevation: reaction {r.joint_reaction_N:.1f} N "
          f"({r.joint_reaction_percent_bw:.0f} % BW), stability ratio {r.stability_ratio:.2f} (limit "
          f"{r.stability_limit:.2f}), head {r.translation_superior_mm:+.2f} mm superior / "
          f"{r.translation_anterior_mm:+.2f} mm anterior ({r.equilibrium_status}), contact "
          f"{r.contact_area_mm2:.0f} mm^2, peak {r.peak_pressure_MPa:.1f} MPa", flush=True)
    e = view.scene.elevations_deg
    print(f"poses {e[0]:g}-{e[-1]:g} deg ({len(e)}): slider '{SLIDER}' in the page's Controls panel; legend on "
          f"the page (F/Fmax, pressure 0-{view.pressure_scale_Pa * 1e-6:g} MPa, muscle key)", flush=True)


__all__ = ["LegendPage", "legend_html", "print_view"]
