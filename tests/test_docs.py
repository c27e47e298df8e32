"""Documentation that runs: the site builds without a warning, every public name has a docstring,
and every `bash` and `python` block of the README and of the tutorials runs.

Conventions of the pages: a ```python block runs in one namespace per page, in order with the
page's ```bash blocks, in a fresh folder that sees the repository's `examples/` and `studies/`; a
block titled ```toml title="name.toml"``` is written to that file first; ```shell and untitled
```toml blocks are shown, not run (the test command itself, a server, the benchmarks). Set-up
segments of a bash line (``python3 -m venv``, ``pip install``) are skipped: the suite already runs
in that environment.
"""

import importlib
import inspect
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs" / "tutorials").glob("*.md"))]
FENCE = re.compile(r"^```(\w+)([^\n]*)\n(.*?)^```", re.M | re.S)
SETUP = re.compile(r"^(python3 -m venv \S+|(\S*/)?pip install .*|bash scripts/test\.sh)$")


def blocks(page: Path):
    """``(kind, info, code)`` of the page's fenced blocks that take part in the run."""
    for kind, info, code in FENCE.findall(page.read_text()):
        title = re.search(r'title="([^"]+)"', info)
        if title:
            yield "file", title.group(1), code
        elif kind in ("python", "bash"):
            yield kind, "", code


def without_setup(script: str) -> str:
    """The bash block with the set-up segments of each line removed and ``.venv/bin/`` pointed at
    the environment running the tests."""
    lines = []
    for line in script.replace("\\\n", " ").splitlines():
        kept = [part.strip() for part in line.split("&&") if not SETUP.match(part.strip())]
        if kept and any(kept):
            lines.append(" && ".join(part for part in kept if part))
    return "\n".join(lines).replace(".venv/bin/", f"{Path(sys.executable).parent}/")


DRIVER = r'''
import json, os, subprocess, sys
steps = json.loads(sys.argv[1])
namespace = {"__name__": "__main__"}
for number, (kind, info, code) in enumerate(steps):
    where = f"block {number + 1} ({kind})"
    if kind == "file":
        with open(info, "w") as handle:
            handle.write(code)
    elif kind == "python":
        print(f"--- {where}", flush=True)
        exec(compile(code, where, "exec"), namespace)
    else:
        print(f"--- {where}: {code}", flush=True)
        done = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", code])
        if done.returncode != 0:
            sys.exit(f"{where} exited with {done.returncode}: {code}")
'''


@pytest.mark.parametrize("page", PAGES, ids=[p.name if p.parent == ROOT else f"tutorials/{p.name}" for p in PAGES])
def test_every_block_of_the_page_runs(page, tmp_path):
    steps = [(kind, info, without_setup(code) if kind == "bash" else code) for kind, info, code in blocks(page)]
    assert steps, f"{page.name} has no block to run"
    for shared in ("examples", "studies"):
        if (ROOT / shared).is_dir():
            (tmp_path / shared).symlink_to(ROOT / shared)
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
           "MPLBACKEND": "Agg"}
    done = subprocess.run([sys.executable, "-c", DRIVER, json.dumps(steps)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, f"{page.name}:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"


def test_ci_runs_exactly_the_readmes_test_command():
    """The README's second command (set up and run the tests) is what `.ci/run` runs, line for line."""
    readme = [code for kind, _, code in blocks(ROOT / "README.md") if kind == "bash"]
    test_command = readme[1].strip().splitlines()
    assert test_command == ["bash scripts/test.sh"]
    ci = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if line.strip() and not line.startswith("#")]
    assert ci == test_command

def test_the_site_builds_without_a_warning(tmp_path):
    """`mkdocs build --strict`: a broken link, a missing page or an unresolved reference fails."""
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}  # the theme's notice about its successor
    done = subprocess.run([str(Path(sys.executable).parent / "mkdocs"), "build", "--strict", "--site-dir",
                           str(tmp_path / "site")], cwd=ROOT, capture_output=True, text=True, timeout=600, env=env)
    assert done.returncode == 0, done.stderr[-4000:]
    assert (tmp_path / "site" / "index.html").is_file()
    index = (tmp_path / "site" / "index.html").read_text()
    for tutorial in ("reproduce", "own-plant", "own-fault", "own-controller", "campaign", "explorer", "export-c", "study"):
        assert f"tutorials/{tutorial}/" in index, tutorial  # the start page links every tutorial
    pages = list((tmp_path / "site").rglob("index.html"))
    print(f"{len(pages)} pages")


PUBLIC_MODULES = ("fuzzyftc", "fuzzyftc.scenarios", "fuzzyftc.simulation", "fuzzyftc.plants", "fuzzyftc.controllers",
                  "fuzzyftc.faults", "fuzzyftc.campaigns", "fuzzyftc.export", "fuzzyftc.explore",
                  "fuzzyftc.tuning", "fuzzyftc.study")


def public_names():
    """``(qualified name, object)`` of every name in the ``__all__`` of the public modules, and of
    the public methods and properties of their classes."""
    seen = set()
    for module_name in PUBLIC_MODULES:
        module = importlib.import_module(module_name)
        yield module_name, module
        for name in module.__all__:
            obj = getattr(module, name)
            if id(obj) in seen or inspect.ismodule(obj) or not (inspect.isclass(obj) or callable(obj)):
                continue
            seen.add(id(obj))
            yield f"{module_name}.{name}", obj
            if inspect.isclass(obj):
                for member, value in vars(obj).items():
                    if member.startswith("_") or not (inspect.isfunction(value) or isinstance(
                            value, (property, staticmethod, classmethod))):
                        continue
                    yield f"{module_name}.{name}.{member}", value


def test_every_public_name_has_a_docstring():
    names = list(public_names())
    missing = [name for name, obj in names
               if not inspect.getdoc(obj.__func__ if isinstance(obj, (staticmethod, classmethod)) else obj)]
    print(f"{len(names) - len(missing)} of {len(names)} public names have docstrings")
    assert not missing, missing
