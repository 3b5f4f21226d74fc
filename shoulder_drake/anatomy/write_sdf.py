"""Regenerate the repository's model package: ``python -m shoulder_drake.anatomy.write_sdf [DIR]``.

Writes the package of the default anatomy with intact articular parameters
and default build options (:func:`.sdf_model.write_model`) into ``sdf/``, or
into ``DIR``, and prints the files written.  A module of its own so that
running it does not execute :mod:`.sdf_model` a second time (the package
imports that one).
"""

from __future__ import annotations

import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from .sdf_model import write_model

    argv = sys.argv[1:] if argv is None else argv
    for p in write_model(Path(argv[0]) if argv else None):
        print(p)  # a command-line entry point: it reports what it wrote
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
