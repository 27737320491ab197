"""Systems as SSP 1.0 archives: write, read, run (our master, libcosim).

``softarm export-ssp SCENARIO [--fmi 2|3] [--controller mfi|efp] --out FILE.ssp`` writes::

    SystemStructure.ssd           the system (SSP 1.0, namespaces ssd/ssc/ssv)
    resources/SoftArm-fmiV.fmu    component "plant"
    resources/SoftArmNav-fmiV.fmu component "controller"
    resources/plant.ssv           plant parameters and the start state (q, q_cmd)
    resources/controller.ssv      the scenario as SoftArmNav parameters (gains, goals, obstacles, q0)
    resources/scenario.toml       the scenario itself (for the metrics of ``softarm run FILE.ssp``)

* Components are listed in the Gauss-Seidel order (controller, then plant); every
  connection is element-wise between FMI 2.0 structured names (``plant.q[3] ->
  controller.q[3]``).  FMI 3.0 (which SSP 1.0 predates) connects whole arrays
  (``plant.q -> controller.q``) and the ssv files still name elements (``goal_pos[2,1]``):
  the project's own convention, read by this module only.
* ``<DefaultExperiment startTime="0" stopTime=duration>`` and, in its annotation
  ``org.softarm-fmu.experiment`` (namespace :data:`SA_NS`), ``<sa:Experiment stepSize=dt
  algorithm="gauss-seidel" primary="plant" monitor="controller" scenario="resources/scenario.toml"/>``:
  SSP 1.0 has no fixed step of its own.  libcosim is given the same step
  (:func:`run_libcosim`); fmu-manipulation-toolbox containers get it from
  :mod:`softarm_fmu.sim.container`.

:func:`read_ssp` checks what it reads, each problem one line naming it: a missing
``SystemStructure.ssd`` or resource, a component that is not a Co-Simulation FMU
(``type``, ``implementation``, the FMU's own interfaces), a parameter or a connection to a
variable the FMU does not have (through :func:`~.system.simulate_system`'s checks).
"""
from __future__ import annotations

import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .. import __version__
from ..errors import FMUError
from ..fmi import FMUFile, load_fmu, parse_element_name
from .system import (FMUComponent, System, SystemDefinitionError, connect, nav_loop,
                     resolve_port)

__all__ = ["SSPError", "SSD_NS", "SSC_NS", "SSV_NS", "SA_NS", "write_ssp", "read_ssp", "SSPSystem",
           "export_ssp", "run_libcosim", "cli_export_ssp"]

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
#: The project's annotation namespace (step size, algorithm, roles, scenario resource).
SA_NS = "https://github.com/softarm-fmu/ssp/1.0"
ANNOTATION_TYPE = "org.softarm-fmu.experiment"
FMU_TYPE = "application/x-fmu-sharedlibrary"


class SSPError(SystemDefinitionError):
    """An SSP archive that cannot be read or run (names the archive and the thing)."""


def _q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


for _p, _n in (("ssd", SSD_NS), ("ssc", SSC_NS), ("ssv", SSV_NS), ("sa", SA_NS)):
    ET.register_namespace(_p, _n)


def _num(x: float) -> str:
    return repr(float(x))


# --------------------------------------------------------------------------- writing
def _element_values(f: FMUFile, key: str, value: Any) -> list[tuple[str, str, float]]:
    """``(structured element name, type, value)`` of one assignment (whole variables split)."""
    base, idx = parse_element_name(key)
    ref = f.variable(base)
    vals = np.asarray(value, dtype=float).reshape(-1)
    if idx is not None or not ref.shape:
        return [(key, ref.type, float(vals[0]))]
    if vals.size == 1:
        vals = np.full(ref.size, vals[0])
    out = []
    for k in range(ref.size):
        ix = np.unravel_index(k, ref.shape)
        out.append((f"{base}[{','.join(str(int(i) + 1) for i in ix)}]", ref.type, float(vals[k])))
    return out


def _ssv(name: str, entries: Sequence[tuple[str, str, float]]) -> str:
    root = ET.Element(_q(SSV_NS, "ParameterSet"), {"version": "1.0", "name": name})
    params = ET.SubElement(root, _q(SSV_NS, "Parameters"))
    for n, t, v in entries:
        p = ET.SubElement(params, _q(SSV_NS, "Parameter"), {"name": n})
        if t == "Boolean":
            ET.SubElement(p, _q(SSV_NS, "Boolean"), {"value": "true" if v else "false"})
        elif t == "Int32":
            ET.SubElement(p, _q(SSV_NS, "Integer"), {"value": str(int(v))})
        else:
            ET.SubElement(p, _q(SSV_NS, "Real"), {"value": _num(v)})
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _connector_names(f: FMUFile, name: str) -> list[str]:
    """FMI 2.0: the structured element names of ``name``; FMI 3.0: the array itself."""
    ref = f.variable(parse_element_name(name)[0])
    if f.fmi_version == 3 or not ref.shape or parse_element_name(name)[1] is not None:
        return [name]
    return [f"{ref.name}[{','.join(str(int(i) + 1) for i in np.unravel_index(k, ref.shape))}]"
            for k in range(ref.size)]


def _scenario_toml(sc: Any) -> str:
    """The scenario as TOML (its own file when it has one)."""
    if getattr(sc, "source", None) is not None and Path(sc.source).is_file():
        return Path(sc.source).read_text()
    from ..world.obstacles import Box, Rectangle, Sphere

    vec = lambda a: "[" + ", ".join(_num(x) for x in np.asarray(a, dtype=float).reshape(-1)) + "]"  # noqa: E731
    lines = [f'name = "{sc.name}"', f"duration = {_num(sc.duration)}", "", "[start]", f"q = {vec(sc.q_start)}"]
    for g in sc.goals:
        lines += ["", "[[goals]]", f"position = {vec(g.position)}", f"tolerance = {_num(g.tolerance)}"]
    for o in sc.obstacles:
        lines += ["", "[[obstacles]]"]
        if isinstance(o, Sphere):
            lines += ['type = "sphere"', f"center = {vec(o.center)}", f"radius = {_num(o.radius)}"]
        elif isinstance(o, Rectangle):
            lines += ['type = "rectangle"', f"center = {vec(o.center)}", f"u = {vec(o.u)}", f"v = {vec(o.v)}",
                      f"size = {vec(o.size)}"]
        elif isinstance(o, Box):
            lines += ['type = "box"', f"center = {vec(o.center)}", f"size = {vec(o.size)}"]
        else:
            raise SSPError(f"obstacle {type(o).__name__} cannot be written to a scenario file")
    return "\n".join(lines) + "\n"


def write_ssp(system: System, scenario: Any, out: str | Path) -> Path:
    """Write ``system`` (FMU components only) and ``scenario`` as an SSP 1.0 archive at ``out``."""
    out = Path(out)
    comps = list(system.components)
    for c in comps:
        if not isinstance(c, FMUComponent):
            raise SSPError(f"component {c.name!r} is a Python component; an SSP archive holds FMUs only")
    files: dict[str, bytes] = {}
    root = ET.Element(_q(SSD_NS, "SystemStructureDescription"),
                      {"version": "1.0", "name": system.name,
                       "generationTool": f"softarm-fmu {__version__} (softarm_fmu.sim.ssp)"})
    sysel = ET.SubElement(root, _q(SSD_NS, "System"), {"name": system.name})
    elements = ET.SubElement(sysel, _q(SSD_NS, "Elements"))
    fmus: dict[str, FMUFile] = {}
    used: dict[str, dict[str, str]] = {c.name: {} for c in comps}  # component -> connector -> kind
    for c in system.connections:
        a, b = fmus.setdefault(c.start_element, _fmu(system.component(c.start_element))), \
            fmus.setdefault(c.end_element, _fmu(system.component(c.end_element)))
        sn, en = _connector_names(a, c.start_connector), _connector_names(b, c.end_connector)
        if len(sn) != len(en):
            raise SSPError(f"connection {c}: {len(sn)} element(s) -> {len(en)} element(s)")
        for x, y in zip(sn, en):
            used[c.start_element][x] = "output"
            used[c.end_element][y] = "input"
    for c in comps:
        f = fmus.setdefault(c.name, _fmu(c))
        res = f"resources/{f.path.name}"
        files[res] = f.path.read_bytes()
        comp = ET.SubElement(elements, _q(SSD_NS, "Component"),
                             {"name": c.name, "type": FMU_TYPE, "source": res, "implementation": "CoSimulation"})
        conns = ET.SubElement(comp, _q(SSD_NS, "Connectors"))
        for name, kind in used[c.name].items():
            con = ET.SubElement(conns, _q(SSD_NS, "Connector"), {"name": name, "kind": kind})
            ET.SubElement(con, _q(SSC_NS, "Real"))
        entries: list[tuple[str, str, float]] = []
        for k, v in {**c.parameters, **c.starts}.items():
            entries += _element_values(f, k, v)
        if entries:
            ssv = f"resources/{c.name}.ssv"
            files[ssv] = _ssv(c.name, entries).encode()
            pb = ET.SubElement(comp, _q(SSD_NS, "ParameterBindings"))
            ET.SubElement(pb, _q(SSD_NS, "ParameterBinding"), {"source": ssv})
    cons = ET.SubElement(sysel, _q(SSD_NS, "Connections"))
    for c in system.connections:
        a, b = fmus[c.start_element], fmus[c.end_element]
        for x, y in zip(_connector_names(a, c.start_connector), _connector_names(b, c.end_connector)):
            ET.SubElement(cons, _q(SSD_NS, "Connection"), {"startElement": c.start_element, "startConnector": x,
                                                          "endElement": c.end_element, "endConnector": y})
    files["resources/scenario.toml"] = _scenario_toml(scenario).encode()
    de = ET.SubElement(root, _q(SSD_NS, "DefaultExperiment"), {"startTime": "0.0", "stopTime": _num(system.duration)})
    anns = ET.SubElement(de, _q(SSD_NS, "Annotations"))
    ann = ET.SubElement(anns, _q(SSC_NS, "Annotation"), {"type": ANNOTATION_TYPE})
    ctrl = system.component(system.monitor) if system.monitor else None
    attrs = {"stepSize": _num(system.dt), "algorithm": system.algorithm, "primary": system.primary,
             "scenario": "resources/scenario.toml"}
    if isinstance(ctrl, FMUComponent):
        attrs.update(monitor=ctrl.name, done=ctrl.done or "", goalTimes=ctrl.goal_times or "",
                     nGoals=ctrl.n_goals or "")
        if ctrl.record:
            attrs["record"] = " ".join(f"{k}={v}" for k, v in ctrl.record.items())
    plant = system.component(system.primary)
    if isinstance(plant, FMUComponent) and plant.setpoints:
        attrs["setpoints"] = " ".join(f"{k}={v}" for k, v in plant.setpoints.items())
    ET.SubElement(ann, _q(SA_NS, "Experiment"), attrs)
    ET.indent(root)
    files["SystemStructure.ssd"] = ('<?xml version="1.0" encoding="UTF-8"?>\n'
                                    + ET.tostring(root, encoding="unicode") + "\n").encode()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for name in ["SystemStructure.ssd", *sorted(k for k in files if k != "SystemStructure.ssd")]:
            info = zipfile.ZipInfo(name, date_time=(2024, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, files[name])
    tmp.replace(out)
    return out


def _fmu(c: Any) -> FMUFile:
    if not isinstance(c, FMUComponent):
        raise SSPError(f"component {c.name!r} is not an FMU")
    return c.fmu if isinstance(c.fmu, FMUFile) else load_fmu(c.fmu)


def export_ssp(scenario: Any, out: str | Path, controller: str = "mfi", fmi: int | str = 2,
               params: Sequence[str] | Mapping[str, Any] | None = None, ideal: bool = False,
               fmu: str | Path | None = None, nav_fmu: str | Path | None = None, avoidance: str = "tip") -> Path:
    """The scenario's closed loop (SoftArmNav + SoftArm) as an SSP archive; see the module docstring.

    ``avoidance="body"``: SoftArmNav in whole-body avoidance mode, the plant's ``phi``, ``length``
    and ``J_body`` connected too (:func:`~softarm_fmu.sim.system.nav_loop`).
    """
    system, sc, _ = nav_loop(scenario, controller, fmi, params, ideal, fmu, nav_fmu, avoidance=avoidance)
    return write_ssp(system, sc, out)


# --------------------------------------------------------------------------- reading
@dataclass
class SSPSystem:
    """What :func:`read_ssp` returns: the runnable system, the scenario, the gains, the folder."""

    system: System
    scenario: Any
    gains: Any
    folder: Path
    path: Path


def _parse_value(el: ET.Element, where: str) -> float:
    for t in ("Real", "Integer", "Boolean"):
        v = el.find(_q(SSV_NS, t))
        if v is not None:
            s = v.get("value", "")
            if t == "Boolean":
                return 1.0 if s.strip().lower() in ("true", "1") else 0.0
            try:
                return float(s)
            except ValueError:
                raise SSPError(f"{where}: value {s!r} is not a number") from None
    raise SSPError(f"{where}: no ssv:Real, ssv:Integer or ssv:Boolean value")


def _parameter_set(root: ET.Element, where: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for p in root.iter(_q(SSV_NS, "Parameter")):
        n = p.get("name")
        if not n:
            raise SSPError(f"{where}: a parameter without a name")
        out[n] = _parse_value(p, f"{where}, parameter {n!r}")
    return out


def read_ssp(path: str | Path, folder: str | Path | None = None) -> SSPSystem:
    """Read an SSP archive (or its extracted folder) written by :func:`write_ssp` or another tool.

    Raises
    ------
    SSPError
        One line naming the archive and what is wrong.
    """
    path = Path(path)
    label = path.name
    if not path.exists():
        raise SSPError(f"SSP {str(path)!r} does not exist")
    if path.is_dir():
        d = path
    else:
        d = Path(folder) if folder is not None else Path(tempfile.mkdtemp(prefix="softarm-ssp-"))
        try:
            with zipfile.ZipFile(path) as z:
                z.extractall(d)
        except zipfile.BadZipFile:
            raise SSPError(f"SSP {label!r} is not a zip archive") from None
    ssd = d / "SystemStructure.ssd"
    if not ssd.is_file():
        raise SSPError(f"SSP {label!r} has no SystemStructure.ssd")
    try:
        root = ET.parse(ssd).getroot()
    except ET.ParseError as exc:
        raise SSPError(f"SSP {label!r}: SystemStructure.ssd is not well-formed XML: {exc}") from None
    if root.tag != _q(SSD_NS, "SystemStructureDescription"):
        raise SSPError(f"SSP {label!r}: SystemStructure.ssd is not an SSP 1.0 system structure description "
                       f"(root {root.tag!r})")
    sysel = root.find(_q(SSD_NS, "System"))
    if sysel is None:
        raise SSPError(f"SSP {label!r}: SystemStructure.ssd has no System")
    sname = sysel.get("name", "system")
    de = root.find(_q(SSD_NS, "DefaultExperiment"))
    exp = de.find(f".//{_q(SA_NS, 'Experiment')}") if de is not None else None
    ea = dict(exp.attrib) if exp is not None else {}
    if de is None or de.get("stopTime") is None:
        raise SSPError(f"SSP {label!r}: no DefaultExperiment stopTime (the duration)")
    if "stepSize" not in ea:
        raise SSPError(f"SSP {label!r}: no step size (annotation {ANNOTATION_TYPE!r}, "
                       f"<sa:Experiment stepSize=...> in the DefaultExperiment)")
    duration = float(de.get("stopTime")) - float(de.get("startTime", "0"))
    dt = float(ea["stepSize"])
    comps: list[FMUComponent] = []
    ctrl_name = ea.get("monitor") or None
    primary = ea.get("primary", "plant")
    record = dict(kv.split("=", 1) for kv in ea.get("record", "").split()) if ea.get("record") else {}
    setpoints = dict(kv.split("=", 1) for kv in ea.get("setpoints", "").split()) if ea.get("setpoints") else {}
    elements = sysel.find(_q(SSD_NS, "Elements"))
    for comp in (elements if elements is not None else []):
        if comp.tag != _q(SSD_NS, "Component"):
            raise SSPError(f"SSP {label!r}: element {comp.get('name')!r} is a {comp.tag.split('}')[-1]}; only "
                           "Components (FMUs) are supported")
        name = comp.get("name", "")
        ctype = comp.get("type", FMU_TYPE)
        if ctype != FMU_TYPE:
            raise SSPError(f"SSP {label!r}: component {name!r} is of type {ctype!r}, expected {FMU_TYPE!r}")
        impl = comp.get("implementation", "any")
        if impl not in ("any", "CoSimulation"):
            raise SSPError(f"SSP {label!r}: component {name!r} asks for implementation {impl!r}; this master runs "
                           "Co-Simulation FMUs only")
        src = comp.get("source", "")
        fpath = d / src
        if not src or not fpath.is_file():
            raise SSPError(f"SSP {label!r}: component {name!r}: resource {src!r} is not in the archive")
        try:
            f = load_fmu(fpath)
        except FMUError as exc:
            raise SSPError(f"SSP {label!r}: component {name!r} ({src}): {exc}") from None
        values: dict[str, float] = {}
        for pb in comp.iter(_q(SSD_NS, "ParameterBinding")):
            psrc = pb.get("source")
            if psrc:
                pp = d / psrc
                if not pp.is_file():
                    raise SSPError(f"SSP {label!r}: component {name!r}: parameter resource {psrc!r} is not in the archive")
                try:
                    values.update(_parameter_set(ET.parse(pp).getroot(), f"SSP {label!r}, {psrc}"))
                except ET.ParseError as exc:
                    raise SSPError(f"SSP {label!r}: {psrc} is not well-formed XML: {exc}") from None
            else:
                values.update(_parameter_set(pb, f"SSP {label!r}, component {name!r}"))
        params: dict[str, float] = {}
        starts: dict[str, Any] = {}
        grouped: dict[str, dict[str, float]] = {}
        for k, v in values.items():
            try:
                port = resolve_port(f, k, f"SSP {label!r}: component {name!r}: parameter {k!r}")
            except SystemDefinitionError as exc:
                raise SSPError(str(exc)) from None
            if port.var.causality == "parameter":
                params[k] = v
            else:
                grouped.setdefault(port.var.name, {})[k] = v
        for base, kv in grouped.items():  # start values: whole variables (one start per state)
            ref = f.variable(base)
            cur = ref.start.copy() if ref.start is not None else np.full(ref.size, np.nan)
            for k, v in kv.items():
                _, idx = parse_element_name(k)
                cur[ref.flat_index(idx) if idx is not None else slice(None)] = v
            starts[base] = [float(x) for x in cur]
        is_ctrl = name == ctrl_name
        comps.append(FMUComponent(
            name, f, parameters=params, starts=starts,
            setpoints=setpoints if name == primary else {},
            record=record if is_ctrl else {},
            done=(ea.get("done") or None) if is_ctrl else None,
            goal_times=(ea.get("goalTimes") or None) if is_ctrl else None,
            n_goals=(ea.get("nGoals") or None) if is_ctrl else None))
    conns = []
    cel = sysel.find(_q(SSD_NS, "Connections"))
    for c in (cel if cel is not None else []):
        a = {k: c.get(k) for k in ("startElement", "startConnector", "endElement", "endConnector")}
        if not a["startElement"] or not a["endElement"]:
            raise SSPError(f"SSP {label!r}: connection {a} to or from the system boundary; not supported")
        conns.append(connect(f"{a['startElement']}.{a['startConnector']}", f"{a['endElement']}.{a['endConnector']}"))
    system = System(sname, comps, _merge_connections(conns, {c.name: c for c in comps}), dt, duration,
                    algorithm=ea.get("algorithm", "gauss-seidel"), primary=primary, monitor=ctrl_name)
    sc = None
    scen = ea.get("scenario")
    if scen:
        sp = d / scen
        if not sp.is_file():
            raise SSPError(f"SSP {label!r}: scenario resource {scen!r} is not in the archive")
        from ..world.scenario import load_scenario

        sc = load_scenario(sp)
    gains = _gains_of(comps, ctrl_name)
    return SSPSystem(system, sc, gains, d, path)


def _merge_connections(conns: Sequence[Any], comps: Mapping[str, FMUComponent]) -> list[Any]:
    """Element connections as written (the master checks each one); kept one per element."""
    return list(conns)


def _gains_of(comps: Sequence[FMUComponent], ctrl: str | None) -> Any:
    from ..controller.gains import Gains, gains_from_overrides

    c = next((x for x in comps if x.name == ctrl), None)
    if c is None:
        return Gains()
    over = {k: float(v) for k, v in c.parameters.items() if k in ("r_gl", "r_l", "dt", "K_omega", "K_v", "c", "v_d",
                                                                    "K_P", "K_D", "K_Pz", "K_Dz", "lambda", "c_e")}
    return gains_from_overrides(over)


# --------------------------------------------------------------------------- running
def run_ssp(path: str | Path, *, progress: bool = False) -> Any:
    """Run the archive with the project's master; the :class:`~softarm_fmu.sim.run.RunOutcome` (metrics)."""
    from .run import _outcome
    from .system import simulate_system

    s = read_ssp(path)
    try:
        res = simulate_system(s.system, progress=progress)
        sc = s.scenario
        if sc is None:
            raise SSPError(f"SSP {Path(path).name!r} names no scenario resource; metrics need its goals")
        extra = {"fmi_version": res.fmi_version, "fmu": res.fmu_path, "ssp": str(Path(path)),
                 "engine": "softarm system master", "error": None}
        return _outcome(res, sc, s.gains, "ssp", extra)
    finally:
        if s.folder != Path(path):
            shutil.rmtree(s.folder, ignore_errors=True)


def run_libcosim(path: str | Path, *, record: Sequence[str] = ("x_tip",)) -> dict[str, Any]:
    """Run the archive in libcosim (``CosimExecution.from_ssp_file``, FMI 2.0 only).

    Returns the primary component's ``record`` outputs per step (row 0 at t = 0), the
    controller's goal times, the number of steps and the wall time of the stepping.
    libcosim's fixed-step algorithm steps all components at once and passes the outputs
    after the step (Jacobi).

    libcosim's SSP loader applies a parameter set to parameters and inputs only: the start
    of a state output (the plant's ``q``, ``initial="exact"``) it skips with the warning
    "Non-input causality for variable plant:q[1]".  Those starts (the archive's, as
    :func:`read_ssp` gives them) are applied here through libcosim's own initial-value API
    (``CosimExecution.real_initial_value``), so the run starts from the archive's state.
    """
    import time

    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)

    s = read_ssp(path)  # the same checks as our master
    try:
        if any(c.fmu.fmi_version != 2 for c in s.system.components if isinstance(c, FMUComponent)):
            raise SSPError(f"SSP {Path(path).name!r}: libcosim runs FMI 2.0 FMUs only")
        ex = CosimExecution.from_ssp_file(str(s.folder), step_size=int(round(s.system.dt * 1e9)))
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
        idx = {n: ex.slave_index_from_instance_name(n) for n in (c.name for c in s.system.components)}
        for c in s.system.components:
            if isinstance(c, FMUComponent):
                _initial_states(ex, idx[c.name], c)
        pidx = idx[s.system.primary]
        vrs = {_str(v.name): v.reference for v in ex.slave_variables(pidx)}
        rec_vrs = {n: [vrs[x] for x in _connector_names(_fmu(s.system.component(s.system.primary)), n)] for n in record}
        n = int(round(s.system.duration / s.system.dt))
        out = {k: np.full((n + 1, len(v)), np.nan) for k, v in rec_vrs.items()}
        wall0 = time.perf_counter()
        # libcosim initialises on the first step; read t = 0 from the primary's start values
        for k in range(n):
            ex.step()
            for name, v in rec_vrs.items():
                out[name][k + 1] = obs.last_real_values(pidx, v)
        wall = time.perf_counter() - wall0
        goals = None
        ctrl = s.system.component(s.system.monitor) if s.system.monitor else None
        if isinstance(ctrl, FMUComponent) and ctrl.goal_times:
            cidx = idx[ctrl.name]
            cv = {_str(v.name): v.reference for v in ex.slave_variables(cidx)}
            ng = int(ctrl.parameters.get(ctrl.n_goals, 1)) if ctrl.n_goals else 1
            names = _connector_names(ctrl.fmu, ctrl.goal_times)[:ng]
            gt = obs.last_real_values(cidx, [cv[x] for x in names])
            goals = [float(x) if x >= 0 else None for x in gt]
        return {"steps": n, "wall_time_s": wall, "goals_reached_at": goals, **out}
    finally:
        if s.folder != Path(path):
            shutil.rmtree(s.folder, ignore_errors=True)


def _initial_states(ex: Any, slave: int, c: FMUComponent) -> None:
    """The component's start values of non-input, non-parameter variables, set in libcosim."""
    f = _fmu(c)
    names = None
    for base, values in c.starts.items():
        ref = f.variable(base)
        if ref.causality in ("input", "parameter"):
            continue  # libcosim's loader has applied these
        if names is None:
            names = {_str(v.name): v.reference for v in ex.slave_variables(slave)}
        for name, v in zip(_connector_names(f, base), np.asarray(values, dtype=float).reshape(-1)):
            if not ex.real_initial_value(slave, names[name], float(v)):
                raise SSPError(f"libcosim refused the start value {c.name}.{name} = {v!r}")


def _str(b: Any) -> str:
    return b.decode() if isinstance(b, bytes) else str(b)


def cli_export_ssp(args: Any) -> int:
    """``softarm export-ssp SCENARIO --out FILE.ssp`` (``--supply``: the loop through SoftArmSupply,
    ``--system FILE.toml``: a system file of ``models/systems``, see :mod:`softarm_fmu.sim.supply`)."""
    out = Path(args.out)
    if out.suffix != ".ssp":
        raise SSPError(f"--out {str(out)!r}: an SSP archive ends in .ssp")
    if getattr(args, "supply", False) or getattr(args, "system", None):
        from .supply import load_system_file, supply_loop

        if getattr(args, "avoidance", "tip") != "tip":
            raise SSPError("--avoidance body with --supply / --system: the supply loop is built in tip mode; "
                           "export the two-FMU loop (without --supply) for body mode")

        if getattr(args, "system", None):
            system, sc, _ = load_system_file(args.system, fmi=int(args.fmi))
        else:
            if bool(getattr(args, "ideal", False)):
                raise SSPError("--ideal and --supply: the supply replaces the pressure channel's lag; "
                               "set plant.tau values with --param instead")
            system, sc, _ = supply_loop(args.scenario, args.controller, int(args.fmi), getattr(args, "param", None))
        print(write_ssp(system, sc, out))
        return 0
    p = export_ssp(args.scenario, out, args.controller, int(args.fmi), getattr(args, "param", None),
                   bool(getattr(args, "ideal", False)), avoidance=getattr(args, "avoidance", "tip"))
    print(p)
    return 0


def cli_run_ssp(args: Any) -> int:
    """``softarm run FILE.ssp``: run the archive with the project's master; results as for a scenario."""
    from .commands import _summary
    from .results import write_outputs

    path = Path(args.scenario)
    if not path.exists():
        raise SSPError(f"SSP {str(path)!r} does not exist")
    out = Path(args.out) if getattr(args, "out", None) else Path("out") / "run" / path.stem
    o = run_ssp(path)
    write_outputs(o, out, plots=not getattr(args, "no_plots", False))
    print(_summary(o.metrics))
    print(f"results in {out}/ (metrics.json, trajectory.csv"
          + ("" if getattr(args, "no_plots", False) else ", snapshots.png, actuators.png, timeseries.png") + ")")
    return 0
