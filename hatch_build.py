"""Build hook: compile the kernels ahead of time into ``shoulder_drake/_aot_kernels`` at install (issue 14).

Runs :mod:`shoulder_drake._aot_build` in a new interpreter of the build
environment (numba and numpy are this hook's dependencies).  A failure (no C
compiler, an unsupported platform) is a warning, not a failed install: the
package then compiles its kernels with numba on first use, as before.
``SHOULDER_DRAKE_AOT=0`` skips the step.
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
from pathlib import Path

from hatchling.builders.hooks.plugin.interface import BuildHookInterface


class CustomBuildHook(BuildHookInterface):
    def initialize(self, version: str, build_data: dict) -> None:
        if self.target_name != "wheel" or os.environ.get("SHOULDER_DRAKE_AOT", "1").strip() == "0":
            return
        package = Path(self.root) / "shoulder_drake"
        target = package / f"_aot_kernels{sysconfig.get_config_var('EXT_SUFFIX')}"
        self.app.display_info("shoulder_drake: compiling the kernels ahead of time (numba pycc, ~20-40 s) ...")
        proc = subprocess.run([sys.executable, str(package / "_aot_build.py"), "--out", str(package)],
                              capture_output=True, text=True)
        if proc.returncode != 0 or not target.exists():
            self.app.display_warning("shoulder_drake: the kernels were not compiled ahead of time; numba compiles "
                                     "them on first use instead.\n" + (proc.stdout + proc.stderr)[-3000:])
            return
        self.app.display_info(proc.stdout.strip())
        if version != "editable":  # an editable install finds it in the source folder
            build_data["force_include"][str(target)] = f"shoulder_drake/{target.name}"
            build_data["pure_python"] = False
            build_data["infer_tag"] = True
