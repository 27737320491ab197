"""The installed wheel works without the checkout.

``python -m build`` makes the sdist and, from it, the wheel (offline:
``--no-isolation``, with setuptools, wheel and build from the test extra); the
wheel is installed with ``--no-deps`` into a fresh venv whose only link to this
environment is a ``.pth`` line that appends this environment's site-packages
*after* the new venv's own (so the dependencies import, the package does not:
the ``.pth`` files of that folder, the editable install's among them, are not
processed).  From an empty folder outside the checkout, ``softarm build`` and
``softarm run fig5`` then use the C sources and the scenario shipped as package
data, and must give the checkout's result.

Part of the default suite (marker ``wheel``, not deselected); about 30 s.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import tarfile
import venv
import zipfile
from pathlib import Path

import pytest

from softarm_fmu.resources import checkout_root

pytestmark = pytest.mark.wheel

ROOT = checkout_root()


def _run(cmd, *, cwd: Path, env: dict | None = None, timeout: float = 300) -> str:
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)
    assert proc.returncode == 0, f"$ {' '.join(map(str, cmd))}\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


@pytest.fixture(scope="module")
def dists(tmp_path_factory) -> dict[str, Path]:
    """The sdist and the wheel built from it by ``python -m build``."""
    if ROOT is None or not (ROOT / "pyproject.toml").is_file():
        pytest.skip("needs the source checkout")
    out = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "build", "--no-isolation", "--outdir", out, ROOT], cwd=out)
    (sdist,) = out.glob("softarm_fmu-*.tar.gz")
    (wheel,) = out.glob("softarm_fmu-*.whl")
    return {"sdist": sdist, "wheel": wheel}


#: Never shipped (as setup.py's ignore patterns): build products, caches, hidden and backup files.
_NOT_SHIPPED = (".pyc", ".pyo", ".pyd", ".o", ".so", ".dylib", ".dll", ".fmu", ".stamp", ".lock")


def _tracked(*tops: str) -> set[str]:
    """Files of the checkout under ``tops`` (as the wheel and the sdist must hold them)."""
    def shipped(p: Path) -> bool:
        rel = p.relative_to(ROOT)
        return (p.is_file() and p.suffix not in _NOT_SHIPPED
                and not any(part == "__pycache__" or part.startswith(".") or part.endswith("~")
                            for part in rel.parts))
    return {p.relative_to(ROOT).as_posix() for t in tops for p in (ROOT / t).rglob("*") if shipped(p)}


def test_wheel_ships_the_sources_and_scenarios_as_package_data(dists):
    with zipfile.ZipFile(dists["wheel"]) as zf:
        names = set(zf.namelist())
    data = {n[len("softarm_fmu/_data/"):] for n in names if n.startswith("softarm_fmu/_data/")}
    assert data == _tracked("fmu_src", "models")
    assert {"fmu_src/SoftArm/model.c", "fmu_src/SoftArm/vr.h", "models/scenarios/fig5.toml"} <= data
    assert not any(n.startswith(("fmu_src/", "models/", "build/", "tests/")) for n in names)
    assert not any(n.endswith((".fmu", ".so", ".pyc")) for n in names)


def test_sdist_holds_what_the_wheel_needs(dists):
    with tarfile.open(dists["sdist"]) as tf:
        names = {n.split("/", 1)[1] for n in tf.getnames() if "/" in n}
    assert {"pyproject.toml", "setup.py", "README.md", "softarm_fmu/resources.py"} <= names
    assert _tracked("fmu_src", "models") <= names


@pytest.fixture(scope="module")
def installed(dists, tmp_path_factory) -> dict:
    """A fresh venv with the wheel (and only the wheel) installed, plus its environment."""
    base = tmp_path_factory.mktemp("wheel-venv")
    env_dir = base / "venv"
    venv.EnvBuilder(with_pip=False, symlinks=os.name != "nt").create(env_dir)
    bindir = env_dir / ("Scripts" if os.name == "nt" else "bin")
    py = bindir / ("python.exe" if os.name == "nt" else "python")
    _run([sys.executable, "-m", "pip", "--python", py, "install", "--no-deps", "--no-index",
          "--disable-pip-version-check", dists["wheel"]], cwd=base)
    purelib = Path(_run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                        cwd=base).strip())
    ours = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    # appended after the venv's own site-packages: dependencies only (softarm_fmu is found first)
    (purelib / "zz_softarm_test_deps.pth").write_text("".join(f"{p}\n" for p in sorted(ours)))
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PYTHONHOME", "SOFTARM_ROOT", "SOFTARM_BUILD_DIR", "VIRTUAL_ENV",
                        "PYTHONSTARTUP", "PYTHONSAFEPATH")}
    env.update(PATH=str(bindir) + os.pathsep + env.get("PATH", ""), VIRTUAL_ENV=str(env_dir),
               XDG_CACHE_HOME=str(base / "cache"), MPLBACKEND="Agg", PYTHONNOUSERSITE="1")
    work = base / "empty"  # cwd outside the checkout
    work.mkdir()
    return {"venv": env_dir, "bin": bindir, "py": py, "env": env, "work": work, "base": base,
            "purelib": purelib}


def test_installed_package_resolves_to_the_wheel(installed):
    code = ("import json, softarm_fmu, softarm_fmu.resources as r; print(json.dumps({"
            "'file': softarm_fmu.__file__, 'installed': r.is_installed(), 'src': str(r.fmu_src_dir()), "
            "'scenarios': str(r.scenarios_dir()), 'build': str(r.default_build_dir())}))")
    info = json.loads(_run([installed["py"], "-c", code], cwd=installed["work"], env=installed["env"]))
    venv_dir = installed["venv"].resolve()
    for key in ("file", "src", "scenarios"):
        assert Path(info[key]).resolve().is_relative_to(venv_dir), (key, info)
    assert ROOT is not None and not Path(info["file"]).resolve().is_relative_to(ROOT.resolve())
    assert info["installed"] is True
    assert Path(info["build"]) == installed["base"] / "cache" / "softarm-fmu" / "fmu"  # not site-packages


def _checkout_fig5(fmu: Path, out: Path) -> dict:
    from softarm_fmu.sim.run import run_scenario
    from softarm_fmu.world.scenario import load_scenario

    # avoidance=None: the mode `softarm run` picks (body where the plant has J_body, tip otherwise)
    return run_scenario(load_scenario("fig5"), "mfi", 2, [], False, fmu, out, plots=False, progress=False,
                        avoidance=None)


def test_softarm_build_and_run_fig5_from_the_wheel(installed, fmu_paths, tmp_path):
    env = dict(installed["env"], SOFTARM_BUILD_DIR=str(tmp_path / "fmu"))
    printed = _run([installed["bin"] / "softarm", "build"], cwd=installed["work"], env=env).split()
    names = [Path(p).name for p in printed]
    # every model of the package is built from the wheel's own sources: the plant first
    assert names[:2] == ["SoftArm-fmi2.fmu", "SoftArm-fmi3.fmu"], names
    assert {"SoftArmNav-fmi2.fmu", "SoftArmNav-fmi3.fmu"} <= set(names), names
    for p in printed:
        assert Path(p).is_file() and Path(p).parent == tmp_path / "fmu"
    out = tmp_path / "run"
    _run([installed["bin"] / "softarm", "run", "fig5", "--out", out], cwd=installed["work"], env=env)
    m = json.loads((out / "metrics.json").read_text())
    assert m["success"] and m["goals_reached"] == m["goals_total"] == 1 and not m["collision"]
    assert Path(m["fmu"]) == tmp_path / "fmu" / "SoftArm-fmi2.fmu"
    ref = _checkout_fig5(fmu_paths[2], tmp_path / "checkout-run")
    assert ref["success"] and m["steps"] == ref["steps"]
    assert m["time_to_goals_s"] == pytest.approx(ref["time_to_goals_s"], abs=1e-9)
    assert m["final_error_m"] == pytest.approx(ref["final_error_m"], rel=1e-6, abs=1e-12)
    # nothing was written into the installed package or next to the empty working folder
    assert not list(installed["venv"].rglob("*.fmu")) and not list(installed["work"].iterdir())
    assert not list(installed["purelib"].joinpath("softarm_fmu").rglob("*.stamp"))
