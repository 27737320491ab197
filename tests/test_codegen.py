"""Generated files agree with the single variable table (softarm_fmu/variables.py).

* the committed ``fmu_src/SoftArm/vr.h`` is what :mod:`softarm_fmu.fmu.codegen` generates;
* the README variable table is what :mod:`softarm_fmu.fmu.readme_table` generates, and that
  table says what ``variables.py`` says;
* every name, value reference, causality, variability, unit and start value in both
  ``modelDescription.xml`` files (read back with fmpy's parser, from the built FMUs)
  matches the table and the C header (parsed here from its text);
* the model structure follows FMI 2.0 section 2.2.8 / FMI 3.0 section 2.4.8, and the
  declared dependencies cover what the FMU actually does (finite perturbations of
  every known through the FMU itself);
* the log categories exist in the C sources.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from fmpy.model_description import read_model_description

from softarm_fmu.fmu import codegen, model_description as md, readme_table
from softarm_fmu.resources import fmu_src_dir, project_root
from softarm_fmu.variables import N_BOOLEAN, N_FLOAT64, VARIABLES, VR_TIME, by_name

ROOT = project_root()


# --------------------------------------------------------------------------- helpers
def expected_scalars() -> list[dict]:
    """FMI 2.0 scalars as variables.py defines them, written out independently of the generator."""
    out = []
    for v in VARIABLES:
        for k in range(v.size):
            if not v.shape:
                name = v.name
            elif len(v.shape) == 1:
                name = f"{v.name}[{k + 1}]" if v.derivative_of is None else f"der({v.derivative_of}[{k + 1}])"
            else:  # matrices and 3-D arrays, row-major
                idx = np.unravel_index(k, v.shape)
                name = f"{v.name}[{','.join(str(int(i) + 1) for i in idx)}]"
            out.append(dict(name=name, vr=v.vr + k, causality=v.causality, variability=v.variability,
                            type="Real" if v.type == "Float64" else "Boolean",
                            unit=v.units[k] if v.type == "Float64" else None,
                            start=None if v.start is None else v.start[k], var=v, k=k))
    return out


def header_defines() -> dict[str, int]:
    """``#define SOFTARM_... <int>`` of the committed vr.h, parsed from its text."""
    text = (fmu_src_dir() / "vr.h").read_text()
    return {m.group(1): int(m.group(2)) for m in re.finditer(r"#define\s+SOFTARM_(\w+)\s+(\d+)", text)}


def c_ident(name: str) -> str:
    return name.replace("(", "_").replace(")", "").replace("__", "_")


# --------------------------------------------------------------------------- vr.h and README
def test_committed_vr_header_is_generated():
    assert (fmu_src_dir() / "vr.h").read_text() == codegen.vr_header()


def test_vr_header_matches_table():
    d = header_defines()
    assert d["N_FLOAT64"] == N_FLOAT64 == 1 + sum(v.size for v in VARIABLES if v.type == "Float64")
    assert d["N_BOOLEAN"] == N_BOOLEAN == 6
    assert d["VR_time"] == VR_TIME == 0
    for v in VARIABLES:
        assert d[f"VR_{c_ident(v.name)}"] == v.vr, v.name
        assert d[f"SIZE_{c_ident(v.name)}"] == v.size, v.name


def test_readme_table_generator_says_what_the_table_says():
    rows = [r for r in readme_table.variables_table().splitlines() if r.startswith("| `")]
    assert len(rows) == len(VARIABLES) + 1
    assert rows[0].startswith("| `time` | independent |")
    for row, v in zip(rows[1:], VARIABLES):
        cells = [c.strip() for c in row.strip("|").split(" | ")]
        name, causality, variability, shape, unit, vrs, start, meaning = cells
        assert name == f"`{v.name}`"
        assert (causality, variability, meaning) == (v.causality, v.variability, v.description)
        assert shape == ("×".join(map(str, v.shape)) if v.shape else "1")
        first, _, last = vrs.partition("–")
        assert int(first) == v.vr and int(last or first) == v.vr + v.size - 1
        if v.type == "Boolean":
            assert unit == "Boolean"
        elif len(set(v.units)) == 1:
            assert unit == v.units[0]
        else:  # every distinct element unit is named
            assert all(u in unit.split(": ")[-1].split(", ") for u in set(v.units))
        if v.start is None:
            assert start == "—"
        else:
            vals = [float(x) for x in start.replace(" (all)", "").split(", ")]
            assert np.allclose(vals if len(vals) == v.size else vals * v.size, v.start, rtol=1e-5, atol=0)


def test_readme_holds_the_generated_table():
    readme = (ROOT / "README.md").read_text()
    assert readme_table.table_in(readme) == readme_table.variables_table(), (
        "README.md's variable table is stale: run python -m softarm_fmu.fmu.readme_table")


def test_replace_table_is_idempotent_and_keeps_the_rest():
    text = "intro\n" + readme_table.BEGIN + "\nold\n" + readme_table.END + "\noutro\n"
    once = readme_table.replace_table(text)
    assert readme_table.replace_table(once) == once
    assert once.startswith("intro\n") and once.endswith("\noutro\n") and "old" not in once
    with pytest.raises(Exception, match="exactly once"):
        readme_table.replace_table("no markers here")


# --------------------------------------------------------------------------- modelDescription.xml
@pytest.fixture(scope="module")
def descriptions(fmu_paths):
    return {v: read_model_description(str(p), validate=True) for v, p in fmu_paths.items()}


def test_fmi2_variables_match_table_and_header(descriptions):
    mdl = descriptions[2]
    assert mdl.fmiVersion == "2.0" and mdl.variableNamingConvention == "structured"
    exp = expected_scalars()
    got = mdl.modelVariables
    assert [v.name for v in got] == [e["name"] for e in exp]
    hdr = header_defines()
    for g, e in zip(got, exp):
        assert g.valueReference == e["vr"], g.name
        assert (g.causality, g.variability, g.type) == (e["causality"], e["variability"], e["type"]), g.name
        assert g.unit == e["unit"], g.name
        assert (None if g.start is None else float(g.start)) == e["start"], g.name
        # the C header's base VR + element index gives the same reference
        assert hdr[f"VR_{c_ident(e['var'].name)}"] + e["k"] == g.valueReference
    units = {u.name for u in mdl.unitDefinitions}
    assert all(v.unit in units for v in got if v.type == "Real")
    assert all(v.unit is not None for v in got if v.type == "Real")  # units on every Real


def test_fmi2_derivatives_point_at_states(descriptions):
    mdl = descriptions[2]
    ders = [v for v in mdl.modelVariables if v.derivative is not None]
    assert [d.name for d in ders] == [f"der(q[{j}])" for j in range(1, 7)]
    assert [d.derivative.name for d in ders] == [f"q[{j}]" for j in range(1, 7)]
    assert [u.variable.name for u in mdl.derivatives] == [d.name for d in ders]
    assert mdl.numberOfContinuousStates == 6


def test_fmi3_variables_match_table_and_header(descriptions):
    mdl = descriptions[3]
    assert mdl.fmiVersion == "3.0" and mdl.variableNamingConvention == "structured"
    got = {v.name: v for v in mdl.modelVariables}
    assert list(got) == ["time"] + [v.name for v in VARIABLES]
    t = got["time"]
    assert (t.valueReference, t.causality, t.variability, t.start) == (VR_TIME, "independent", "continuous", None)
    hdr = header_defines()
    for v in VARIABLES:
        g = got[v.name]
        assert g.valueReference == v.vr == hdr[f"VR_{c_ident(v.name)}"], v.name
        assert g.type == v.type and (g.causality, g.variability) == (v.causality, v.variability)
        assert tuple(g.shape) == v.shape
        assert g.unit == (v.common_unit() if v.type == "Float64" else None), v.name
        if v.type == "Float64" and v.common_unit() is None:
            assert "mixed units" in g.description  # the element units are documented instead
        if v.start is None:
            assert g.start is None
        else:
            assert [float(x) for x in g.start.split()] == list(v.start)
    assert got["der(q)"].derivative is got["q"]
    assert [u.variable.name for u in mdl.derivatives] == ["der(q)"]
    assert mdl.numberOfContinuousStates == 6


def _xml_root(fmu: Path):
    import xml.etree.ElementTree as ET
    import zipfile

    with zipfile.ZipFile(fmu) as zf:
        return ET.fromstring(zf.read("modelDescription.xml"))


def test_interfaces_and_capabilities(fmu_paths, descriptions):
    for v, mdl in descriptions.items():
        for iface in (mdl.modelExchange, mdl.coSimulation):
            assert iface is not None and iface.modelIdentifier == "SoftArm"
            assert iface.canGetAndSetFMUstate and iface.canSerializeFMUstate
        assert mdl.coSimulation.canHandleVariableCommunicationStepSize
        de = mdl.defaultExperiment
        assert float(de.stopTime) == 10.0 and float(de.stepSize) == 0.02
    assert descriptions[2].modelExchange.providesDirectionalDerivative
    assert descriptions[2].coSimulation.providesDirectionalDerivative
    root = _xml_root(fmu_paths[3])  # fmpy does not read FMI 3.0's plural attribute name
    for iface in ("ModelExchange", "CoSimulation"):
        el = root.find(iface)
        assert el.get("providesDirectionalDerivatives") == "true"
        assert el.get("providesAdjointDerivatives") == "true"
        assert el.get("canGetAndSetFMUState") == el.get("canSerializeFMUState") == "true"
    # Model Exchange signals step events (saturated is discrete): the importer must call
    # CompletedIntegratorStep
    assert root.find("ModelExchange").get("needsCompletedIntegratorStep") == "true"
    assert _xml_root(fmu_paths[2]).find("ModelExchange").get("completedIntegratorStepNotNeeded") == "false"
    assert all(mdl.modelExchange.needsCompletedIntegratorStep for mdl in descriptions.values())


def test_c_start_values_are_the_descriptions_start_values(fmu_paths, descriptions):
    """The values the C code starts with (read in Initialization Mode) equal the XML start values."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    for v, mdl in descriptions.items():
        cls = FMU2Slave if v == 2 else FMU3Slave
        fmu = cls(guid=mdl.guid, unzipDirectory=extract(str(fmu_paths[v])), modelIdentifier="SoftArm",
                  instanceName=f"start{v}")
        fmu.instantiate()
        try:
            if v == 2:
                fmu.setupExperiment(startTime=0.0)
                fmu.enterInitializationMode()
            else:
                fmu.enterInitializationMode(startTime=0.0)
            starts = [x for x in mdl.modelVariables if x.start is not None and x.type in ("Real", "Float64")]
            assert len(starts) == sum(x.size for x in VARIABLES if x.start is not None) if v == 2 else \
                len(starts) == sum(1 for x in VARIABLES if x.start is not None)
            for x in starts:
                want = [float(s) for s in x.start.split()]
                got = fmu.getReal([x.valueReference]) if v == 2 else \
                    fmu.getFloat64([x.valueReference], nValues=len(want))
                assert list(got) == want, x.name
            fmu.exitInitializationMode()
            fmu.terminate()
        finally:
            fmu.freeInstance()


def _distinctive(x: float) -> bool:
    """Not 0 and not of the form +-{1, 2, 5} x 10^n: a number unlikely to appear in C by chance."""
    if x == 0.0:
        return False
    m = abs(x) / 10.0 ** np.floor(np.log10(abs(x)))
    return not any(np.isclose(m, k, rtol=1e-12, atol=0) for k in (1.0, 2.0, 5.0, 10.0))


_C_NUMBER = re.compile(r"(?<![\w.])(\d+\.\d*(?:[eE][-+]?\d+)?|\d*\.\d+(?:[eE][-+]?\d+)?|\d+[eE][-+]?\d+)")


def test_c_defaults_come_only_from_the_generated_table():
    """No start value of the table is typed into the C sources or the C driver (vr.h holds them)."""
    starts = {x for v in VARIABLES if v.start is not None and v.type == "Float64" for x in v.start}
    distinctive = {abs(x) for x in starts if _distinctive(x)}
    assert {0.015, 60000.0, 0.09, 2.5e5, 1.2e5} <= distinctive  # r, E, l0, q_max[6], q[6]
    files = [p for p in sorted(fmu_src_dir().glob("*.[ch]")) if p.name != "vr.h"]
    files.append(ROOT / "tests" / "c" / "driver.c")
    for path in files:
        text = re.sub(r"/\*.*?\*/|//[^\n]*", " ", path.read_text(), flags=re.S)  # code, not comments
        found = {float(m) for m in _C_NUMBER.findall(text)} & distinctive
        assert not found, f"{path.name} types in start value(s) {sorted(found)}; use SOFTARM_START_FLOAT64 (vr.h)"
    text = (fmu_src_dir() / "fmu_instance.c").read_text()
    assert "SOFTARM_START_FLOAT64" in text and "#ifdef SOFTARM_START_FLOAT64" not in text


def test_log_categories_exist_in_the_c_sources(descriptions):
    text = "".join(p.read_text() for p in list(fmu_src_dir().glob("*.[ch]")))
    for mdl in descriptions.values():
        names = [c.name for c in mdl.logCategories]
        assert names == [n for n, _ in md.LOG_CATEGORIES]
        for n in names:
            assert f'"{n}"' in text, f"log category {n!r} is not used by the C sources"
    headers = "".join(p.read_text() for p in fmu_src_dir().glob("*.h"))
    in_c = re.findall(r'#define\s+SA_LOG_\w+\s+"(\w+)"', headers)
    assert in_c and set(in_c) == {n for n, _ in md.LOG_CATEGORIES}


# --------------------------------------------------------------------------- model structure
def test_fmi2_model_structure_lists(descriptions):
    mdl = descriptions[2]
    outputs = [v.name for v in mdl.modelVariables if v.causality == "output"]
    assert [u.variable.name for u in mdl.outputs] == outputs
    # InitialUnknowns (FMI 2.0 section 2.2.8): outputs with initial approx/calculated, calculated
    # parameters, states and derivatives with initial approx/calculated; q is initial="exact"
    expected = [v.name for v in mdl.modelVariables
                if (v.causality == "output" and v.initial in ("approx", "calculated"))
                or v.causality == "calculatedParameter"
                or (v.derivative is not None and v.initial in ("approx", "calculated"))]
    assert [u.variable.name for u in mdl.initialUnknowns] == expected
    assert "q[1]" not in expected and "der(q[1])" in expected and "x_tip[1]" in expected
    index = {v.name: i for i, v in enumerate(mdl.modelVariables)}
    for lst in (mdl.outputs, mdl.derivatives, mdl.initialUnknowns):
        assert [index[u.variable.name] for u in lst] == sorted(index[u.variable.name] for u in lst)


def test_fmi2_dependencies_are_knowns_of_their_section(descriptions):
    mdl = descriptions[2]
    states = {v.derivative.name for v in mdl.modelVariables if v.derivative is not None}
    for u in list(mdl.outputs) + list(mdl.derivatives):
        for d in u.dependencies:  # Outputs / Derivatives: inputs, states, independent variable
            assert d.causality == "input" or d.name in states, (u.variable.name, d.name)
    for u in mdl.initialUnknowns:
        for d in u.dependencies:  # InitialUnknowns: inputs and initial="exact" variables
            assert d.causality == "input" or d.initial == "exact", (u.variable.name, d.name)
    dep = {u.variable.name: [d.name for d in u.dependencies] for u in mdl.derivatives}
    for j in range(1, 7):
        assert dep[f"der(q[{j}])"] == [f"q_cmd[{j}]", f"q[{j}]"]


def test_fmi3_model_structure_lists(descriptions):
    mdl = descriptions[3]
    assert [u.variable.name for u in mdl.outputs] == [v.name for v in VARIABLES if v.causality == "output"]
    assert [u.variable.name for u in mdl.derivatives] == ["der(q)"]
    assert {u.variable.name for u in mdl.initialUnknowns} == {
        v.name for v in VARIABLES if v.causality == "output" and v.name != "q"} | {"der(q)"}
    der = mdl.derivatives[0]
    assert sorted(d.name for d in der.dependencies) == ["q", "q_cmd"]


def _fmi2_outputs(slave, mdl, values: dict[int, float]):
    """Reset, set ``values`` (vr -> value) before initialisation, initialise; read every unknown."""
    slave.reset()
    slave.setupExperiment(startTime=0.0)
    slave.setReal(list(values), list(values.values()))
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    reals = [v.valueReference for v in mdl.modelVariables if v.type == "Real"]
    bools = [v.valueReference for v in mdl.modelVariables if v.type == "Boolean"]
    out = dict(zip(reals, slave.getReal(reals)))
    out.update(zip(bools, [float(b) for b in slave.getBoolean(bools)]))
    return out


def test_declared_dependencies_cover_the_fmus_behaviour(fmu_paths, descriptions):
    """Perturb every known (states, inputs, parameters) through the FMU and see what changes.

    A change beyond rounding in an unknown that does not list the known as a dependency is
    an error (InitialUnknowns for all knowns, Outputs/Derivatives for states and inputs).
    Conversely, every declared state dependency of a continuous output shows up.
    """
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    mdl = descriptions[2]
    unzip = extract(str(fmu_paths[2]))
    slave = FMU2Slave(guid=mdl.guid, unzipDirectory=unzip, modelIdentifier="SoftArm", instanceName="deps")
    slave.instantiate()
    try:
        byname = {v.name: v for v in mdl.modelVariables}
        name_of = {v.valueReference: v.name for v in mdl.modelVariables}
        init = {u.variable.valueReference: {d.valueReference for d in u.dependencies} for u in mdl.initialUnknowns}
        run = {u.variable.valueReference: {d.valueReference for d in u.dependencies}
               for u in list(mdl.outputs) + list(mdl.derivatives)}
        qmin, qmax = np.array(by_name("q_min").start), np.array(by_name("q_max").start)
        rng = np.random.default_rng(7)
        seen: dict[int, set[int]] = {vr: set() for vr in run}
        knowns = [v for v in mdl.modelVariables if v.causality in ("parameter", "input")
                  or v.initial == "exact"]
        for trial in range(4):
            q = qmin + (qmax - qmin) * rng.uniform(0.1, 0.9, 6)
            u = qmin + (qmax - qmin) * rng.uniform(0.1, 0.9, 6)
            base = {byname[f"q[{j + 1}]"].valueReference: q[j] for j in range(6)}
            base.update({byname[f"q_cmd[{j + 1}]"].valueReference: u[j] for j in range(6)})
            y0 = _fmi2_outputs(slave, mdl, base)
            for kn in knowns:
                vr = kn.valueReference
                x0 = base.get(vr, float(kn.start))
                # a step well inside every range and positive-parameter constraint
                dx = 1e-3 * (abs(x0) if x0 != 0 else 1.0)
                if kn.name.startswith("q_min"):
                    dx = -dx
                y1 = _fmi2_outputs(slave, mdl, {**base, vr: x0 + dx})
                for out_vr in init:
                    change = abs(y1[out_vr] - y0[out_vr])
                    # beyond rounding: absolutely, or relatively for elements of small magnitude
                    # (J_body near the base in m/Pa: ~1e-9, its changes ~1e-12)
                    if change > 1e-10 * (1.0 + abs(y0[out_vr])) or change > 1e-7 * abs(y0[out_vr]):
                        assert vr in init[out_vr], (
                            f"{name_of[out_vr]} changes with {kn.name} "
                            f"(by {change:g}) but InitialUnknowns does not list it")
                        if out_vr in run and (kn.causality == "input" or kn.name.startswith("q[")):
                            assert vr in run[out_vr], (name_of[out_vr], kn.name)
                            seen[out_vr].add(vr)
        for out in mdl.outputs:
            if out.variable.type == "Real" and not out.variable.name.startswith("q["):
                declared = {d.valueReference for d in out.dependencies}
                assert declared == seen[out.variable.valueReference], (
                    f"{out.variable.name}: declared {sorted(declared)}, observed {sorted(seen[out.variable.valueReference])}")
    finally:
        slave.terminate()
        slave.freeInstance()


# --------------------------------------------------------------------------- generator details
def test_generated_xml_is_schema_valid_without_a_build(tmp_path):
    from fmpy.validation import validate_fmu

    token = md.instantiation_token("ab" * 16)
    for v in (2, 3):
        d = tmp_path / f"fmi{v}"
        (d / "sources").mkdir(parents=True)
        (d / "modelDescription.xml").write_text(md.model_description(v, token, ["model.c", f"fmi{v}Functions.c"]))
        if v == 3:
            (d / "sources" / "buildDescription.xml").write_text(md.build_description(["model.c", "fmi3Functions.c"]))
        assert validate_fmu(str(d)) == []


def test_unknown_unit_is_rejected(monkeypatch):
    from softarm_fmu.errors import BuildError

    monkeypatch.delitem(md.UNIT_BASE, "m/Pa")
    with pytest.raises(BuildError, match="m/Pa"):
        md.fmi2_model_description("{t}")


def test_instantiation_token_follows_the_digest():
    a = md.instantiation_token("0" * 64)
    b = md.instantiation_token("0" * 63 + "1")
    c = md.instantiation_token("1" + "0" * 63)
    assert re.fullmatch(r"\{[0-9a-f]{8}-[0-9a-f]{4}-5[0-9a-f]{3}-[89ab][0-9a-f]{3}-[0-9a-f]{12}\}", a)
    assert a == md.instantiation_token("0" * 64) and a != c
    assert a == b  # only the first 128 bits are used
