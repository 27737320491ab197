"""The command line as a user sees it: exit status, one line on stderr, no traceback.

Most tests run ``python -m softarm_fmu.cli`` as a subprocess (what a user sees is the
point): Ctrl-C (SIGINT) and SIGTERM mid-run, ``--out`` that cannot be used, bounds of
the recording and of the analysis, bad scenario files and names, parameter bounds,
worker caps and extracted-FMU clean-up, the build stamp, strict JSON.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from softarm_fmu.errors import OutputError, ParameterError, RunIncomplete, ScenarioError
from softarm_fmu.outdir import check_out_dir, json_safe, staged_dir

ROOT = Path(__file__).resolve().parents[1]

TINY = """
name = "tiny"
duration = 2.0
[[goals]]
position = [0.03, 0.01, 0.115]
[[obstacles]]
type = "sphere"
center = [0.10, 0.10, 0.10]
radius = 0.02
"""

#: A run that does not end by itself for a long time (goal 5 m away, 6000 s at dt = 0.02).
LONG = """
name = "long"
duration = 6000.0
[[goals]]
position = [5.0, 0.0, 0.115]
"""


def _env(fmu_paths, tmp: Path | None = None) -> dict[str, str]:
    env = dict(os.environ)
    env["SOFTARM_BUILD_DIR"] = str(Path(fmu_paths[2]).parent)
    env.pop("SOFTARM_DEBUG", None)
    if tmp is not None:
        env["TMPDIR"] = str(tmp)
    return env


def softarm(fmu_paths, *args: str, tmp: Path | None = None, timeout: float = 600,
            cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "softarm_fmu.cli", *args], capture_output=True, text=True,
                          env=_env(fmu_paths, tmp), timeout=timeout, cwd=cwd)


def _default_sigint() -> None:
    # a test session started in the background of a non-interactive shell (``pytest &``)
    # ignores SIGINT, and a child inherits that: Python then raises no KeyboardInterrupt
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(fmu_paths, *args: str, tmp: Path | None = None) -> subprocess.Popen:
    """``python -m softarm_fmu.cli ARGS`` with SIGINT at its default, as from a terminal."""
    return subprocess.Popen([sys.executable, "-m", "softarm_fmu.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=_env(fmu_paths, tmp),
                            preexec_fn=_default_sigint)


def one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def user_error(p: subprocess.CompletedProcess, *needles: str) -> str:
    assert p.returncode == 2, (p.returncode, p.stderr)
    line = one_line(p.stderr)
    for n in needles:
        assert n in line, (n, line)
    return line


@pytest.fixture()
def tiny(tmp_path: Path) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return p


def _write(tmp_path: Path, name: str, text: str | bytes) -> Path:
    p = tmp_path / name
    (p.write_bytes if isinstance(text, bytes) else p.write_text)(text)
    return p


def _wait_for_steps(proc: subprocess.Popen, seconds: float) -> None:
    time.sleep(seconds)
    assert proc.poll() is None, "the run ended before it could be interrupted"


def _wait_for_stepping(proc: subprocess.Popen, settle: float = 2.0, timeout: float = 120.0) -> None:
    """Wait until ``proc`` has loaded an FMU's binary (an extracted ``binaries/`` library in its
    memory map), then ``settle`` seconds: the run is stepping then, however fast the machine
    (the long scenario takes about 10 s here), and not still importing."""
    maps = Path(f"/proc/{proc.pid}/maps")
    if not maps.exists():  # no procfs (not Linux): a fixed wait, enough on this project's machine
        _wait_for_steps(proc, 8.0)
        return
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        assert proc.poll() is None, "the run ended before it could be interrupted"
        try:
            if "/binaries/" in maps.read_text():
                break
        except OSError:
            pass
        time.sleep(0.05)
    else:
        raise AssertionError(f"no FMU binary loaded after {timeout} s")
    _wait_for_steps(proc, settle)


def _extracted(tmp: Path) -> list[str]:
    """fmpy extraction folders (``tmp*`` holding a modelDescription.xml) in ``tmp``."""
    return sorted(p.name for p in tmp.iterdir() if p.is_dir() and (p / "modelDescription.xml").is_file())


# ----------------------------------------------------------------------------- 4: Ctrl-C, atomic results


def test_sigint_in_run_keeps_the_partial_recording_and_exits_130(fmu_paths, tmp_path: Path) -> None:
    sc = _write(tmp_path, "long.toml", LONG)
    out = tmp_path / "out"
    out.mkdir()
    (out / "snapshots.png").write_bytes(b"old picture")  # of an earlier run: must not survive
    proc = start(fmu_paths, "run", str(sc), "--fmu", str(fmu_paths[2]), "--out", str(out))
    _wait_for_stepping(proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    line = one_line(err)
    assert line.startswith("softarm run: interrupted") and str(out) in line and "complete" in line
    m = json.loads((out / "metrics.json").read_text())
    assert m["complete"] is False and "KeyboardInterrupt" in m["error"]
    assert 0 < m["steps"] < 300000
    rows = (out / "trajectory.csv").read_text().splitlines()
    assert len(rows) == m["steps"] + 2  # header + samples 0..steps
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "trajectory.csv"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".out")] == []  # no staging left


def test_no_plots_run_replaces_the_folder_without_stale_pictures(fmu_paths, tiny: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert softarm(fmu_paths, "run", str(tiny), "--fmu", str(fmu_paths[2]), "--out", str(out)).returncode == 0
    assert (out / "snapshots.png").is_file()
    p = softarm(fmu_paths, "run", str(tiny), "--fmu", str(fmu_paths[2]), "--out", str(out), "--no-plots")
    assert p.returncode == 0, p.stderr
    assert sorted(x.name for x in out.iterdir()) == ["metrics.json", "trajectory.csv"]
    assert json.loads((out / "metrics.json").read_text())["complete"] is True


def test_an_interrupt_while_writing_leaves_the_old_result(fmu_paths, tiny: Path, tmp_path: Path,
                                                          monkeypatch) -> None:
    from softarm_fmu.evaluation import plots
    from softarm_fmu.sim.run import execute
    from softarm_fmu.sim.results import write_outputs

    o = execute(tiny, fmu=fmu_paths[2])
    out = tmp_path / "out"
    write_outputs(o, out, plots=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, "plot_actuators", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_outputs(o, out, plots=True)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert [p.name for p in tmp_path.iterdir()] == ["out", "tiny.toml"]


def test_staged_dir_replaces_the_folder_as_a_whole(tmp_path: Path) -> None:
    out = tmp_path / "r"
    out.mkdir()
    (out / "a").write_text("old")
    (out / "b").write_text("old")
    with staged_dir(out) as st:
        (st / "a").write_text("new")
        assert (out / "a").read_text() == "old" and (out / "b").exists()
    assert sorted(p.name for p in out.iterdir()) == ["a"] and (out / "a").read_text() == "new"
    with pytest.raises(RuntimeError):
        with staged_dir(out) as st:
            (st / "a").write_text("newer")
            raise RuntimeError
    assert (out / "a").read_text() == "new" and [p.name for p in tmp_path.iterdir()] == ["r"]


def test_sigint_in_bench_stops_the_workers_and_leaves_the_old_result(fmu_paths, tmp_path: Path) -> None:
    out = tmp_path / "bench"
    private = tmp_path / "tmp"
    private.mkdir()
    first = softarm(fmu_paths, "bench", "--seeds", "1", "--out", str(out))
    assert first.returncode == 0, first.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    # 1000 seeds take about 40 s here: the interrupt after 8 s lands while the pool runs
    proc = start(fmu_paths, "bench", "--seeds", "1000", "--workers", "2", "--out", str(out), tmp=private)
    _wait_for_steps(proc, 8.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    line = one_line(err)
    assert line.startswith("softarm bench: interrupted") and "as it was" in line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # environments.json too
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".bench")] == []
    time.sleep(1.0)
    assert _extracted(private) == []


@pytest.mark.parametrize("workers", ["1", "2"])
def test_sigint_in_sweep_stops_it_and_leaves_the_old_result(fmu_paths, tmp_path: Path, workers: str) -> None:
    """Ctrl-C in ``softarm sweep``, serial (the interrupted run must not become an error row of a
    sweep that goes on) or in a pool (its processes stopped, their extracted FMUs removed)."""
    out = tmp_path / "sweep"
    private = tmp_path / "tmp"
    private.mkdir()
    first = softarm(fmu_paths, "sweep", "--env", "paper", "--seeds", "1", "--param", "K_P=4", "--no-plots",
                    "--out", str(out))
    assert first.returncode == 0, first.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    # 2 x 1000 runs take a minute or more here: the interrupt lands while they run
    proc = start(fmu_paths, "sweep", "--env", "paper", "--seeds", "1000", "--param", "K_P=4,7", "--no-plots",
                 "--workers", workers, "--out", str(out), tmp=private)
    if workers == "1":
        _wait_for_stepping(proc)
    else:  # the FMU binaries are loaded in the pool's processes, not in this one
        _wait_for_steps(proc, 8.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    line = one_line(err)
    assert line.startswith("softarm sweep: interrupted") and "as it was" in line, line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    time.sleep(1.0)
    assert _extracted(private) == []


def test_a_sweep_in_a_pool_leaves_no_extracted_fmu(fmu_paths, tmp_path: Path) -> None:
    private = tmp_path / "tmp"
    private.mkdir()
    p = softarm(fmu_paths, "sweep", "--env", "paper", "--seeds", "3", "--param", "K_P=4,7", "--duration", "2",
                "--no-plots", "--workers", "2", "--out", str(tmp_path / "sweep"), tmp=private)
    assert p.returncode == 0, p.stderr
    assert "6 runs" in p.stdout and "2 processes" in p.stdout, p.stdout
    assert sorted(private.iterdir()) == [], sorted(private.iterdir())


# ----------------------------------------------------------------------------- 5: --out checked first


@pytest.mark.parametrize("verb", ["run", "build", "bench", "demo", "analyze"])
@pytest.mark.parametrize("kind", ["file", "under_file", "unwritable"])
def test_unusable_out_is_one_line_before_any_work(fmu_paths, tiny: Path, tmp_path: Path, verb: str,
                                                  kind: str) -> None:
    f = tmp_path / "afile"
    f.write_text("x")
    if kind == "file":
        out, needle = f, "is a file"
    elif kind == "under_file":
        out, needle = f / "sub", "is a file"
    else:
        out, needle = Path("/proc/softarm-out"), "not writable"  # read-only even for root
    args = {"run": ["run", str(tiny), "--fmu", str(fmu_paths[2])], "build": ["build", "--fmi", "2"],
            "bench": ["bench", "--seeds", "1"], "demo": ["demo"], "analyze": ["analyze", "--quick"]}[verb]
    t0 = time.perf_counter()
    p = softarm(fmu_paths, *args, "--out", str(out))
    user_error(p, f"softarm {verb}: error:", str(out), needle)
    assert time.perf_counter() - t0 < 30  # refused before the computation (analyze takes 25 s or more)
    assert f.read_text() == "x"


def test_out_holding_foreign_files_is_refused(fmu_paths, tiny: Path, tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    p = softarm(fmu_paths, "run", str(tiny), "--fmu", str(fmu_paths[2]), "--out", str(tmp_path))
    user_error(p, "notes.txt", "softarm did not write")
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_check_out_dir_creates_the_parents(tmp_path: Path) -> None:
    p = check_out_dir(tmp_path / "a" / "b" / "c")
    assert p.parent.is_dir() and not p.exists()
    with pytest.raises(OutputError, match="is a file"):
        check_out_dir(Path(__file__))


# ----------------------------------------------------------------------------- 6: bounded recording / analysis


@pytest.mark.parametrize("duration,param,needle", [
    ("1e7", None, "MiB"), ("1e300", None, "recording limit"), ("40.0", "dt=1e-7", "MiB"),
])
def test_runs_beyond_the_recording_bound_are_refused(fmu_paths, tmp_path: Path, duration: str,
                                                    param: str | None, needle: str) -> None:
    sc = _write(tmp_path, "s.toml", TINY.replace("duration = 2.0", f"duration = {duration}"))
    extra = ["--param", param] if param else []
    t0 = time.perf_counter()
    p = softarm(fmu_paths, "run", str(sc), "--fmu", str(fmu_paths[2]), "--out", str(tmp_path / "o"), *extra)
    user_error(p, "duration / dt", needle)
    assert time.perf_counter() - t0 < 30 and not (tmp_path / "o").exists()


def test_analyze_refuses_a_dt_it_cannot_finish(fmu_paths, tmp_path: Path) -> None:
    t0 = time.perf_counter()
    p = softarm(fmu_paths, "analyze", "--quick", "--param", "dt=1e-6", "--out", str(tmp_path / "a"))
    user_error(p, "dt = 1e-06", "min", "MiB", "use dt >=")
    assert time.perf_counter() - t0 < 30


# ----------------------------------------------------------------------------- 7: scenario files


@pytest.mark.parametrize("content,needle", [
    (b'name = "t\xff"\nduration = 1.0\n', "UTF-8"),
    ('name = "d"\nduration = 1.0\nx = ' + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),
])
def test_unreadable_scenarios_are_scenario_errors(fmu_paths, tmp_path: Path, content, needle: str) -> None:
    from softarm_fmu.world.scenario import load_scenario

    sc = _write(tmp_path, "bad.toml", content)
    with pytest.raises(ScenarioError, match=needle):
        load_scenario(sc)
    user_error(softarm(fmu_paths, "run", str(sc), "--fmu", str(fmu_paths[2])), str(sc), needle)


# ----------------------------------------------------------------------------- 8, 9: parameter bounds


@pytest.mark.parametrize("param,needle", [
    ("plant.r=1e-300", "plant.r"), ("plant.E=1e-300", "plant.E"), ("K_v=1e308", "K_v"),
    ("v_d=1e300", "v_d"), ("K_omega=1e308", "K_omega"), ("plant.q_min[3]=6", "q_min[3]"),
])
def test_extreme_parameters_are_refused_naming_them(fmu_paths, tiny: Path, tmp_path: Path, param: str,
                                                   needle: str) -> None:
    out = tmp_path / "o"
    p = softarm(fmu_paths, "run", str(tiny), "--fmu", str(fmu_paths[2]), "--param", param, "--out", str(out))
    line = user_error(p, needle)
    assert "q_cmd" not in line and not out.exists()


def test_a_non_finite_set_point_names_the_controller_not_the_fmu(fmu_paths) -> None:
    from softarm_fmu.sim.cosim import ControllerBase, simulate
    from softarm_fmu.variables import Q_START_DEFAULT

    class Bad(ControllerBase):
        def step(self, *v):
            return [0.0, 0.0, float("nan"), 0.5, 0.5, 1.2e5]

    with pytest.raises(RunIncomplete) as ei:
        simulate(fmu_paths[2], Q_START_DEFAULT, 0.1, 0.02, lambda p: Bad())
    cause = ei.value.__cause__
    assert isinstance(cause, ParameterError)
    assert "the controller produced a non-finite set-point q_cmd[3] = nan" in str(cause)
    assert "check the gains" in str(cause)


def test_bench_with_a_bad_plant_parameter_is_refused_before_any_run(fmu_paths, tmp_path: Path) -> None:
    t0 = time.perf_counter()
    p = softarm(fmu_paths, "bench", "--seeds", "3", "--param", "plant.r=-1", "--out", str(tmp_path / "b"))
    user_error(p, "plant.r = -1")
    assert time.perf_counter() - t0 < 30 and not (tmp_path / "b").exists()


# ----------------------------------------------------------------------------- 10: workers, extracted FMUs


def test_bench_caps_its_workers_and_removes_their_extracted_fmus(fmu_paths, tmp_path: Path) -> None:
    private = tmp_path / "tmp"
    private.mkdir()
    assert _extracted(private) == []
    p = softarm(fmu_paths, "bench", "--seeds", "1", "--workers", "48", "--out", str(tmp_path / "b"), tmp=private)
    assert p.returncode == 0, p.stderr
    cap = min(3, len(os.sched_getaffinity(0)))
    assert f"workers: 48 requested, using {cap}" in p.stdout
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["workers_used"] == cap
    if cap >= 2:
        p = softarm(fmu_paths, "bench", "--seeds", "1", "--workers", "2", "--out", str(tmp_path / "b"),
                    tmp=private)
        assert p.returncode == 0, p.stderr
    assert _extracted(private) == []


def test_sigterm_of_run_removes_the_extracted_fmu(fmu_paths, tmp_path: Path) -> None:
    private = tmp_path / "tmp"
    private.mkdir()
    sc = _write(tmp_path, "long.toml", LONG)
    proc = start(fmu_paths, "run", str(sc), "--fmu", str(fmu_paths[2]), "--out", str(tmp_path / "o"), tmp=private)
    _wait_for_stepping(proc, settle=1.0)
    assert len(_extracted(private)) == 1
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGTERM
    assert _extracted(private) == []


def test_the_clean_up_can_be_entered_again_by_the_sigterm_handler(fmu_paths, tmp_path: Path) -> None:
    """A pool worker that is running its exit handlers (inside ``remove_extracted``) when the pool
    terminates it gets SIGTERM there, and the handler removes the folders again: that must not
    wait for itself (it did, with a plain lock, and hung the pool's ``terminate``)."""
    code = (
        "import os, signal, threading\n"
        "from softarm_fmu.fmi import extract, load_fmu\n"
        f"f = load_fmu({str(fmu_paths[2])!r})\n"
        "extract._install_sigterm()\n"
        "with extract._LOCK:  # as inside remove_extracted at exit\n"
        "    print(f.unzipdir, flush=True)\n"
        "    os.kill(os.getpid(), signal.SIGTERM)  # the handler runs here, in this thread\n"
        "print('not reached', flush=True)\n")
    private = tmp_path / "tmp"
    private.mkdir()
    env = {**os.environ, "TMPDIR": str(private), "PYTHONPATH": str(ROOT)}
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env)
    assert p.returncode == -signal.SIGTERM, p.stderr[-2000:]
    unzipped = Path(p.stdout.split()[0])
    assert unzipped.parent == private and not unzipped.exists() and "not reached" not in p.stdout


# ----------------------------------------------------------------------------- 11: analyze on allowed values


def test_analyze_with_the_null_space_targets_disabled_writes_the_whole_report(fmu_paths, tmp_path: Path) -> None:
    out = tmp_path / "a"
    out.mkdir()
    (out / "report.md").write_text("stale")
    p = softarm(fmu_paths, "analyze", "--quick", "--param", "lambda=0", "--out", str(out))
    assert p.returncode == 0, p.stderr[-2000:]
    names = sorted(x.name for x in out.iterdir())
    assert names == sorted(["report.json", "report.md", "bode.png", "nyquist.png", "root_locus.png", "maps.png",
                            "steps.png", "tau_sweep.png"])
    assert (out / "report.md").read_text() != "stale"


def test_analyze_refuses_an_overflowing_gain(fmu_paths, tmp_path: Path) -> None:
    user_error(softarm(fmu_paths, "analyze", "--quick", "--param", "K_P=1e308", "--out", str(tmp_path / "a")),
               "K_P")


def test_steps_figure_without_validated_loops(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from softarm_fmu.analysis import figures

    a = SimpleNamespace(steps=[], data={"pd_stop": {"validation": {"skipped": "unstable"}}})
    p = figures.steps(a, tmp_path)
    assert p.is_file() and p.stat().st_size > 500


def test_an_interrupted_analysis_report_leaves_the_old_one(tmp_path: Path, monkeypatch) -> None:
    from types import SimpleNamespace

    from softarm_fmu.analysis import figures, report

    out = tmp_path / "a"
    out.mkdir()
    (out / "report.md").write_text("old")

    def interrupted(a, d):
        raise KeyboardInterrupt

    monkeypatch.setattr(figures, "make_all", interrupted)
    with pytest.raises(KeyboardInterrupt):
        report.write_report(SimpleNamespace(data={"x": 1}), out)
    assert [p.name for p in out.iterdir()] == ["report.md"] and (out / "report.md").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a"]


# ----------------------------------------------------------------------------- 12: scenario names


@pytest.mark.parametrize("name", ["/abs/x", "../../x", "..", "a/b", ".hidden"])
def test_scenario_names_must_be_plain_file_names(fmu_paths, tmp_path: Path, name: str) -> None:
    sc = _write(tmp_path, "n.toml", TINY.replace('name = "tiny"', f'name = "{name}"'))
    p = softarm(fmu_paths, "run", str(sc), "--fmu", str(fmu_paths[2]), cwd=tmp_path)
    user_error(p, "name", "plain file-name component")
    assert not (tmp_path / "out").exists() and not Path("/abs").exists()


# ----------------------------------------------------------------------------- 13: build stamp


def test_a_truncated_fmu_is_rebuilt(tmp_path: Path) -> None:
    from softarm_fmu.fmu.build import build_fmu, is_up_to_date, read_stamp

    fmu = build_fmu(2, tmp_path)
    good = fmu.read_bytes()
    assert read_stamp(fmu)["fmu_size"] == len(good)
    fmu.write_bytes(good[: len(good) // 2])
    assert not is_up_to_date(2, tmp_path)
    again = build_fmu(2, tmp_path)
    assert again == fmu and zipfile.is_zipfile(fmu) and fmu.read_bytes() == good
    assert is_up_to_date(2, tmp_path)


# ----------------------------------------------------------------------------- 14: later assignments win


def test_later_plant_assignment_wins_in_the_fmu(fmu_paths, tiny: Path, tmp_path: Path) -> None:
    out = tmp_path / "o"
    p = softarm(fmu_paths, "run", str(tiny), "--fmu", str(fmu_paths[2]), "--no-plots", "--out", str(out),
                "--param", "plant.tau=0.2", "--param", "plant.tau[3]=0", "--param", "plant.tau=0.3")
    assert p.returncode == 0, p.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["plant_values"]["tau"] == [0.3] * 6  # read back from the FMU after initialisation


# ----------------------------------------------------------------------------- 15: workspace, strict JSON


@pytest.mark.parametrize("old,new,key", [
    ("position = [0.03, 0.01, 0.115]", "position = [1e300, 0.01, 0.115]", "goals[0].position"),
    ("center = [0.10, 0.10, 0.10]", "center = [0.10, -1e9, 0.10]", "obstacles[0].center"),
    ("radius = 0.02", "radius = 1e300", "obstacles[0].radius"),
])
def test_goals_and_obstacles_lie_within_the_workspace(fmu_paths, tmp_path: Path, old: str, new: str,
                                                     key: str) -> None:
    sc = _write(tmp_path, "w.toml", TINY.replace(old, new))
    user_error(softarm(fmu_paths, "run", str(sc), "--fmu", str(fmu_paths[2])), key, "workspace bound")


def test_metrics_json_is_strict_json(fmu_paths, tiny: Path, tmp_path: Path) -> None:
    from softarm_fmu.sim.results import write_json

    def no_constants(c):
        raise AssertionError(f"{c} in JSON")

    p = tmp_path / "x.json"
    write_json(p, {"a": float("inf"), "b": [float("nan"), 1.0], "c": {"d": -float("inf")}})
    assert json.loads(p.read_text(), parse_constant=no_constants) == {"a": None, "b": [None, 1.0], "c": {"d": None}}
    assert json_safe((1, float("nan"))) == [1, None]
    out = tmp_path / "o"
    assert softarm(fmu_paths, "run", str(tiny), "--fmu", str(fmu_paths[2]), "--no-plots",
                   "--out", str(out)).returncode == 0
    json.loads((out / "metrics.json").read_text(), parse_constant=no_constants)
