"""Build hook: compile the kernels ahead of time into ``shoulder_drake/_aot_kernels`` at install (issue 14).

Runs :mod:`shoulder_drake._aot_build` in a new interpreter of the build
environment (numba and numpy are this hook's dependencies).  An editable
install gets the module in its source folder; a wheel gets it from a
temporary folder (the source tree is left as it was).  A failure (no C
compiler, an unsupported platform, a compile that hangs) is a warning, not a
failed install: the package then compiles its kernels with numba on first
use, as before.  ``SHOULDER_DRAKE_AOT=0`` skips the step.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

#: Longest the compile may take (s); it takes 20-40 s on 2 cores.
TIMEOUT_S = 900


class CustomBuildHook(BuildHookInterface):
    _scratch: str | None = None

    def initialize(self, version: str, build_data: dict) -> None:
        if self.target_name != "wheel" or os.environ.get("SHOULDER_DRAKE_AOT", "1").strip() == "0":
            return
        package = Path(self.root) / "shoulder_drake"
        editable = version == "editable"  # an editable install finds the module in the source folder
        if not editable:  # the wheel's module is built in a scratch folder, removed in finalize
            self._scratch = tempfile.mkdtemp(prefix="shoulder_drake_aot_")
        out = package if editable else Path(self._scratch)
        env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")  # no __pycache__ left in the source tree
        target = out / f"_aot_kernels{sysconfig.get_config_var('EXT_SUFFIX')}"
        self.app.display_info("shoulder_drake: compiling the kernels ahead of time (numba pycc, ~20-40 s) ...")
        try:
            proc = subprocess.run([sys.executable, str(package / "_aot_build.py"), "--out", str(out)],
                                  capture_output=True, text=True, errors="replace", timeout=TIMEOUT_S, env=env)
            failed = proc.returncode != 0 or not target.exists()
            output = proc.stdout + proc.stderr
        except Exception as exc:  # noqa: BLE001 - a timeout, no interpreter: the package still installs
            failed, output = True, f"{type(exc).__name__}: {exc}"
        if failed:
            self.app.display_warning("shoulder_drake: the kernels were not compiled ahead of time; numba compiles "
                                     "them on first use instead.\n" + output[-3000:])
            return
        self.app.display_info(output.strip())
        if not editable:
            build_data["force_include"][str(target)] = f"shoulder_drake/{target.name}"
            build_data["pure_python"] = False
            build_data["infer_tag"] = True

    def finalize(self, version: str, build_data: dict, artifact_path: str) -> None:
        if self._scratch:
            shutil.rmtree(self._scratch, ignore_errors=True)
