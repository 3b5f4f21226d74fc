"""Every README snippet runs as printed (issue 16).

The extractor is generic: every fenced block of the README is found, in
order, whoever added it.

* ``python`` blocks run verbatim, in order, in one namespace (as a reader
  would paste them into one session: later blocks use ``a``, ``paths``, ...
  from earlier ones), in a fresh interpreter in a temporary working folder
  (snippets that write ``results`` write there).
* A block preceded by an HTML comment ``<!-- readme-test: skip: REASON -->``
  is reported as skipped with that reason (for instance a snippet that needs
  a model file that is not part of the repository).
* ``bash`` blocks are reported as skipped with their reason: they show
  command syntax with ``[optional]`` parts and placeholders, so they are not
  runnable verbatim; the commands themselves are tested in ``tests/test_cli*.py``
  and beside their features.  A bash block whose every line is a plain
  ``shoulder-drake`` command (no brackets, no ``...``) of a cheap kind
  (``paths``, ``forces``, ``anatomy``) does run.
"""

from __future__ import annotations

import os
import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
FENCE = re.compile(r"^```(\w*)\s*$")
SKIP = re.compile(r"<!--\s*readme-test:\s*skip:\s*(.*?)\s*-->")
CHEAP_COMMANDS = ("paths", "forces", "anatomy")


def readme_blocks(text: str) -> list[dict]:
    """Fenced blocks: language, code, first line number, the section heading and a skip reason (or None)."""
    blocks, lines = [], text.splitlines()
    heading, k = "", 0
    while k < len(lines):
        line = lines[k]
        if line.startswith("#"):
            heading = line.lstrip("#").strip()
        m = FENCE.match(line)
        if m:
            lang, start = m.group(1), k + 1
            k += 1
            body = []
            while k < len(lines) and not lines[k].startswith("```"):
                body.append(lines[k])
                k += 1
            prev = next((lines[j] for j in range(start - 2, -1, -1) if lines[j].strip()), "")
            s = SKIP.search(prev)
            blocks.append({"lang": lang, "code": "\n".join(body) + "\n", "line": start, "heading": heading,
                           "skip": s.group(1) if s else None})
        k += 1
    return blocks


def _runnable_bash(code: str) -> list[list[str]] | None:
    cmds = [ln.strip() for ln in code.splitlines() if ln.strip() and not ln.strip().startswith("#")]
    if not cmds or any(("[" in c or "..." in c or "|" in c or "&&" in c) for c in cmds):
        return None
    argvs = [shlex.split(c) for c in cmds]
    if all(a[0] == "shoulder-drake" and len(a) > 1 and a[1] in CHEAP_COMMANDS for a in argvs):
        return argvs
    return None


BLOCKS = readme_blocks(README.read_text(encoding="utf-8"))
PARAMS = [pytest.param(b, id=f"L{b['line']}-{b['lang'] or 'text'}") for b in BLOCKS]


def test_the_extractor_finds_every_block():
    text = "# T\n```python\nx = 1\n```\n<!-- readme-test: skip: needs a file -->\n```python\nopen('f')\n```\n" \
           "## U\n```bash\nshoulder-drake paths --json\n```\n"
    b = readme_blocks(text)
    assert [x["lang"] for x in b] == ["python", "python", "bash"]
    assert b[0]["code"] == "x = 1\n" and b[0]["skip"] is None and b[1]["skip"] == "needs a file"
    assert b[2]["heading"] == "U" and _runnable_bash(b[2]["code"]) == [["shoulder-drake", "paths", "--json"]]
    assert _runnable_bash("shoulder-drake forces [--json]\n") is None
    assert sum(x["lang"] == "python" for x in BLOCKS) >= 5  # the README's own examples are found


RUNNER = """
import json, sys, traceback
blocks = json.load(open(sys.argv[1], encoding="utf-8"))
ns = {"__name__": "__readme__"}
for b in blocks:
    code = compile(b["code"], "README.md:%d (%s)" % (b["line"], b["heading"]), "exec")
    exec(code, ns)
    print("ok README.md:%d" % b["line"], flush=True)
view = ns.get("view")
if hasattr(view, "close"):
    view.close()
"""


def test_readme_python_blocks_run_verbatim(tmp_path):
    """All ``python`` blocks, in order, in one namespace, in a fresh interpreter in a temporary folder.

    A fresh process: no threads of other tests (Meshcat servers) in it when a block starts a
    process pool, and no state shared with the test session.
    """
    import json
    import subprocess
    import sys

    blocks = [b for b in BLOCKS if b["lang"] == "python" and not b["skip"]]
    assert blocks
    (tmp_path / "blocks.json").write_text(json.dumps(blocks), encoding="utf-8")
    (tmp_path / "runner.py").write_text(RUNNER, encoding="utf-8")
    env = dict(os.environ, PYTHONUTF8="1")
    res = subprocess.run([sys.executable, "runner.py", "blocks.json"], cwd=tmp_path, capture_output=True, text=True,
                         timeout=1500, env=env)
    done = [ln for ln in res.stdout.splitlines() if ln.startswith("ok README.md:")]
    assert res.returncode == 0, f"ran {done}; failed:\n{res.stderr[-3000:]}"
    assert len(done) == len(blocks)


@pytest.mark.parametrize("block", [p for p in PARAMS if p.values[0]["lang"] != "python" or p.values[0]["skip"]])
def test_readme_block_not_run_as_python(block, capsys):
    """Blocks not run above: reported as skipped with their reason, or run if a cheap plain command."""
    if block["skip"]:
        pytest.skip(f"README line {block['line']}: {block['skip']}")
    if block["lang"] in ("bash", "sh", "console"):
        argvs = _runnable_bash(block["code"])
        if argvs is None:
            pytest.skip(f"README line {block['line']} ({block['heading']}): bash syntax with optional parts or "
                        "long-running commands; the commands are tested in tests/test_cli*.py")
        from shoulder_drake.cli import main

        for argv in argvs:
            assert main(argv[1:]) == 0, argv
        capsys.readouterr()
        return
    pytest.skip(f"README line {block['line']}: a {block['lang'] or 'plain'} block, not code")
