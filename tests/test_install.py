"""A wheel built from the checkout holds every part of gaitlib and installs on its own.

The wheel is built from a copy of the checkout's files (git's tracked and untracked,
ignored ones left out: what a clean clone holds, and the checkout gets no ``build/``),
without build isolation, so the venv's setuptools must be the one pyproject.toml asks
for.  Installed with ``pip install --no-deps --target T``, ``python -m gaitlib --help``
runs from a directory outside the repository with ``PYTHONPATH=T``, every part imported
from T (the dependencies come from the venv; the venv's own editable install of the
checkout is what every other test runs on).
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
PACKAGE_DIR = PYPROJECT["tool"]["setuptools"]["package-dir"]  # package -> folder
PACKAGES = PYPROJECT["tool"]["setuptools"]["packages"]
# Files the wheel must carry besides the Python modules, as globs in the checkout.
DATA = ["models/*.urdf", "models/*.toml", "library/presets/*.toml", "library/SCHEMA.md",
        "web/*.html", "web/*.js", "web/*.css", "web/vendor/*"]


def _setuptools_needed() -> str | None:
    """Why the wheel cannot be built without isolation here, or None."""
    want = next((r for r in PYPROJECT["build-system"]["requires"] if r.startswith("setuptools")), "setuptools")
    m = re.search(r">=\s*([\d.]+)", want)
    try:
        have = importlib.metadata.version("setuptools")
    except importlib.metadata.PackageNotFoundError:
        return f"setuptools is not installed in this venv (pyproject.toml builds with {want!r})"
    if m and _version(have) < _version(m.group(1)):
        return f"this venv has setuptools {have}; pyproject.toml builds with {want!r}"
    return None


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(p) for p in re.findall(r"\d+", text)[:3])


def _wheel_path(checkout_path: str) -> str:
    """Where a checkout file lands in the wheel: generator/spec.py -> gaitlib/generator/spec.py."""
    folder, _, rest = checkout_path.partition("/")
    for package, where in PACKAGE_DIR.items():
        if where == folder:
            return package.replace(".", "/") + "/" + rest
    raise KeyError(checkout_path)


def _source_files() -> list[str]:
    """The checkout's files a clean clone would hold (relative, posix)."""
    try:
        out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, check=True,
                             capture_output=True).stdout.decode()
        return sorted(f for f in out.split("\0") if f and (ROOT / f).is_file())
    except (OSError, subprocess.CalledProcessError):
        skip = {".git", ".venv", "build", "__pycache__", ".pytest_cache", ".ruff_cache"}
        return sorted(p.relative_to(ROOT).as_posix() for p in ROOT.rglob("*")
                      if p.is_file() and not skip & set(p.relative_to(ROOT).parts)
                      and not any(part.endswith(".egg-info") for part in p.parts))


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    why = _setuptools_needed()
    if why:
        pytest.skip(why)
    src = tmp_path_factory.mktemp("clone")
    for f in _source_files():
        (src / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, src / f)
    out = tmp_path_factory.mktemp("wheel")
    run = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                          "-w", str(out), str(src)], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    (whl,) = out.glob("gaitlib-*.whl")
    return whl


def test_every_sub_package_is_declared():
    """Each folder with an __init__.py under a mapped folder is in pyproject's ``packages``
    (setuptools installs only those: a forgotten one is missing from the wheel)."""
    found = set()
    for package, folder in PACKAGE_DIR.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder).parts
            if ".venv" not in rel and "__pycache__" not in rel:
                found.add(".".join((package, *rel)))
    missing = sorted(found - set(PACKAGES))
    assert not missing, f"sub-packages not listed in pyproject.toml [tool.setuptools] packages: {missing}"


def test_the_wheel_holds_every_module_and_the_package_data(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    files = _source_files()
    modules = [f for f in files if f.endswith(".py") and f.split("/")[0] in PACKAGE_DIR.values()]
    data = [f for f in files if any(Path(f).match(g) and f.count("/") == g.count("/") for g in DATA)]
    assert len(data) >= 9, data  # the globs still find the files
    for package in PACKAGES:
        assert package.replace(".", "/") + "/__init__.py" in names, package
    missing = [f for f in modules + data if _wheel_path(f) not in names]
    assert not missing, f"not in {wheel.name}: {missing}"


def test_the_installed_wheel_runs_outside_the_checkout(wheel, tmp_path):
    target, elsewhere = tmp_path / "target", tmp_path / "elsewhere"
    elsewhere.mkdir()
    run = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target),
                          str(wheel)], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    env = dict(os.environ, PYTHONPATH=str(target))
    env.pop("PYTHONSAFEPATH", None)
    helped = subprocess.run([sys.executable, "-m", "gaitlib", "--help"], cwd=elsewhere, env=env,
                            capture_output=True, text=True, timeout=120)
    assert helped.returncode == 0, helped.stderr
    assert "usage" in helped.stdout.lower() and "serve" in helped.stdout
    probe = ("import importlib, json, gaitlib\n"
             "from gaitlib.models import robot_config\n"
             "mods = {m: importlib.import_module(m).__file__ for m in json.loads(input())}\n"
             "print(json.dumps({'modules': mods, 'urdf': robot_config()['urdf_path'], 'path': list(gaitlib.__path__)}))")
    wanted = sorted(set(PACKAGES) | {"gaitlib.cli", "gaitlib.generator.spec", "gaitlib.library.reader"})
    out = subprocess.run([sys.executable, "-c", probe], cwd=elsewhere, env=env, input=json.dumps(wanted),
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    where = {m: Path(f).resolve() for m, f in got["modules"].items()}
    outside = {m: str(f) for m, f in where.items() if not f.is_relative_to(target.resolve())}
    assert not outside, f"imported from outside {target}: {outside}"
    assert Path(got["urdf"]).resolve().is_relative_to(target.resolve())
    assert all(not Path(p).resolve().is_relative_to(ROOT) for p in got["path"]), got["path"]


def test_the_wheel_requires_numpy_and_h5py_only_and_names_the_extras(wheel):
    """``pip install gaitlib`` brings numpy and h5py only (the reader, interpolation, exports); the
    solver and the web stack come with the extras ``solve``, ``server`` (and ``all``)."""
    with zipfile.ZipFile(wheel) as z:
        (meta,) = [n for n in z.namelist() if n.endswith(".dist-info/METADATA")]
        text = z.read(meta).decode()
    requires = [v.strip() for k, v in (ln.split(":", 1) for ln in text.splitlines() if ":" in ln)
                if k == "Requires-Dist"]
    core = sorted(re.split(r"[<>=!~ ;\[]", r)[0].lower() for r in requires if "extra ==" not in r)
    assert core == ["h5py", "numpy"], requires
    extras = {v.strip() for k, v in (ln.split(":", 1) for ln in text.splitlines() if ":" in ln)
              if k == "Provides-Extra"}
    assert {"solve", "server", "all", "dev"} <= extras, extras
    of = lambda extra: {re.split(r"[<>=!~ ;\[]", r)[0].lower() for r in requires if f'extra == "{extra}"' in r}
    assert {"drake", "casadi", "matplotlib", "tqdm"} <= of("solve") and {"fastapi", "uvicorn", "viser"} <= of("server")
    assert of("all") == {"gaitlib"}  # gaitlib[solve,server,dask]
