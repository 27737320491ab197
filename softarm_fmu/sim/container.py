"""A system as one container FMU, built by fmu-manipulation-toolbox's container support.

``softarm export-container SCENARIO [--fmi 2|3] [--controller mfi|efp] --out FILE.fmu``:
the closed loop of :func:`softarm_fmu.sim.system.nav_loop` (SoftArmNav then SoftArm) is
described in the toolbox's own JSON format (its SSP reader, marked alpha, does not apply
parameter bindings, so the JSON carries the scenario as ``start`` values) and
``fmu_manipulation_toolbox.assembly.Assembly`` builds the container: FMI 2.0 interface,
``sequential`` scheduling in the declared order (the embedded FMUs step one after the
other, each with the outputs just computed: Gauss-Seidel, as our master), the system's
step as the container's step, every element-wise connection as a ``link``, and the
plant's ``x_tip``, ``q`` and the controller's ``goal_time`` exposed as outputs
(``x_tip[1]`` ...).  The container runs in ``fmpy simulate`` (its DefaultExperiment: stop
time = duration, step = dt) and, as one FMI 2.0 slave, in libcosim
(:func:`run_container_libcosim`): there the loop keeps its Gauss-Seidel order, which
libcosim's own fixed-step algorithm over the SSP's two components does not (Jacobi).
"""
from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import SoftArmError
from .ssp import _connector_names, _element_values, _fmu
from .system import FMUComponent, System, SystemDefinitionError, nav_loop

__all__ = ["container_description", "build_container", "export_container", "cli_export_container",
           "run_container", "run_container_libcosim", "EXPOSED"]

#: Outputs the container exposes: (component role, variable).
EXPOSED: tuple[tuple[str, str], ...] = (("primary", "x_tip"), ("primary", "q"), ("monitor", "goal_time"))


class ContainerError(SystemDefinitionError):
    """The container cannot be built (the toolbox's message, one line)."""


def container_description(system: System, name: str) -> dict[str, Any]:
    """The toolbox's JSON description of ``system`` (FMU file names as the embedded FMUs' names)."""
    comps = list(system.components)
    names: dict[str, str] = {}
    for c in comps:
        if not isinstance(c, FMUComponent):
            raise ContainerError(f"component {c.name!r} is not an FMU; a container embeds FMUs only")
        f = _fmu(c)
        if f.fmi_version != 2:
            raise ContainerError(f"component {c.name!r} is FMI {f.fmi_version}.0; the container embeds the FMI 2.0 FMUs")
        names[c.name] = f.path.name
    links = []
    for cn in system.connections:
        a, b = _fmu(system.component(cn.start_element)), _fmu(system.component(cn.end_element))
        for x, y in zip(_connector_names(a, cn.start_connector), _connector_names(b, cn.end_connector)):
            links.append([names[cn.start_element], x, names[cn.end_element], y])
    start = []
    for c in comps:
        f = _fmu(c)
        for k, v in {**c.parameters, **c.starts}.items():  # type: ignore[union-attr]
            for n, t, x in _element_values(f, k, v):
                start.append([names[c.name], n, str(int(x)) if t in ("Int32", "Boolean") else repr(float(x))])
    outputs = []
    for role, var in EXPOSED:
        cname = system.primary if role == "primary" else system.monitor
        if cname is None:
            continue
        f = _fmu(system.component(cname))
        if not f.has(var):
            continue
        for x in _connector_names(f, var):
            outputs.append([names[cname], x, x if role == "primary" else f"{cname}.{x}"])
    return {"name": name, "step_size": float(system.dt), "sequential": system.algorithm == "gauss-seidel",
            "mt": False, "auto_link": False, "auto_input": False, "auto_output": False, "auto_parameter": False,
            "fmu": [names[c.name] for c in comps], "link": links, "output": outputs, "start": start}


def build_container(system: System, out: str | Path) -> Path:
    """Build the container FMU of ``system`` at ``out`` with the toolbox."""
    from fmu_manipulation_toolbox.assembly import Assembly, AssemblyError

    out = Path(out).resolve()
    with tempfile.TemporaryDirectory(prefix="softarm-container-") as tmp:
        d = Path(tmp)
        for c in system.components:
            shutil.copyfile(_fmu(c).path, d / _fmu(c).path.name)
        desc = container_description(system, out.name)
        (d / "container.json").write_text(json.dumps(desc, indent=1))
        try:
            asm = Assembly("container.json", fmu_directory=d)
            asm.make_fmu(fmi_version=2)
        except (AssemblyError, Exception) as exc:  # the toolbox raises its own and plain errors
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ContainerError(f"fmu-manipulation-toolbox could not build the container: {msg}") from exc
        built = d / out.name
        if not built.is_file():
            raise ContainerError(f"fmu-manipulation-toolbox wrote no {out.name} (files: {sorted(p.name for p in d.iterdir())})")
        _set_default_experiment(built, system)
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(built), out)
    return out


def _set_default_experiment(fmu: Path, system: System) -> None:
    """Stop time = duration, step = dt in the container's modelDescription (``fmpy simulate`` uses them)."""
    import re
    import zipfile

    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode("utf-8")
                de = (f'<DefaultExperiment startTime="0" stopTime="{float(system.duration)!r}" '
                      f'stepSize="{float(system.dt)!r}"/>')
                text, n = re.subn(r"<DefaultExperiment[^>]*/>", de, text)
                if n == 0:
                    text = text.replace("<ModelVariables>", de + "\n  <ModelVariables>", 1)
                data = text.encode("utf-8")
            zout.writestr(item, data)
    tmp.replace(fmu)


def export_container(scenario: Any, out: str | Path, controller: str = "mfi",
                     params: Sequence[str] | Mapping[str, Any] | None = None, ideal: bool = False,
                     fmu: str | Path | None = None, nav_fmu: str | Path | None = None,
                     avoidance: str = "tip") -> Path:
    """The scenario's closed loop (SoftArmNav + SoftArm, FMI 2.0) as one container FMU at ``out``
    (``avoidance="body"``: SoftArmNav in whole-body avoidance mode)."""
    system, _, _ = nav_loop(scenario, controller, 2, params, ideal, fmu, nav_fmu, avoidance=avoidance)
    return build_container(system, out)


def run_container(path: str | Path, duration: float, dt: float) -> dict[str, Any]:
    """Step the container FMU with fmpy (``fmpy.simulate_fmu``); x_tip per step, goal times, wall time."""
    import time

    from fmpy import simulate_fmu

    wall0 = time.perf_counter()
    res = simulate_fmu(str(path), stop_time=duration, step_size=dt, output_interval=dt,
                       output=[f"x_tip[{i}]" for i in (1, 2, 3)] + [f"controller.goal_time[{i}]" for i in range(1, 9)])
    wall = time.perf_counter() - wall0
    x = np.column_stack([res[f"x_tip[{i}]"] for i in (1, 2, 3)])
    gt = [float(res[f"controller.goal_time[{i}]"][-1]) for i in range(1, 9)]
    return {"t": np.asarray(res["time"]), "x_tip": x, "goal_time": gt, "wall_time_s": wall,
            "steps": int(round(duration / dt))}


def run_container_libcosim(path: str | Path, duration: float, dt: float) -> dict[str, Any]:
    """Step the container FMU as one slave of libcosim (``CosimExecution.from_step_size``).

    Returns the same as :func:`run_container` (``x_tip`` per step with row 0 the first
    step's end, goal times, wall time of the stepping).
    """
    import time

    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=int(round(dt * 1e9)))
    idx = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(path), instance_name="loop"))
    if idx < 0:  # libcosim returns no slave for an FMU it cannot load: never step it
        raise ContainerError(f"libcosim could not load the container FMU {Path(path).name!r}")
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    vrs = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
    xv = [vrs[f"x_tip[{i}]"] for i in (1, 2, 3)]
    gv = [vrs[n] for n in sorted((n for n in vrs if n.startswith("controller.goal_time[")),
                                 key=lambda n: int(n[n.index("[") + 1:-1]))]
    n = int(round(duration / dt))
    x = np.full((n, 3), np.nan)
    wall0 = time.perf_counter()
    for k in range(n):
        ex.step()
        x[k] = obs.last_real_values(idx, xv)
    wall = time.perf_counter() - wall0
    gt = [float(v) for v in obs.last_real_values(idx, gv)]
    return {"x_tip": x, "goal_time": gt, "wall_time_s": wall, "steps": n}


def cli_export_container(args: Any) -> int:
    """``softarm export-container SCENARIO --out FILE.fmu``."""
    out = Path(args.out)
    if out.suffix != ".fmu":
        raise ContainerError(f"--out {str(out)!r}: a container FMU ends in .fmu")
    if str(getattr(args, "fmi", "2")) != "2":
        raise ContainerError("--fmi 3: the container embeds the FMI 2.0 FMUs (its interface is FMI 2.0)")
    print(export_container(args.scenario, out, args.controller, getattr(args, "param", None),
                           bool(getattr(args, "ideal", False)), avoidance=getattr(args, "avoidance", "tip")))
    return 0


del SoftArmError
