"""Generate the SoftArm ``modelDescription.xml`` (FMI 2.0 and 3.0) and ``buildDescription.xml``.

Everything about the variables comes from :data:`softarm_fmu.variables.VARIABLES`;
this module adds only what the table does not hold: the SI definition of each
unit, the log categories, the default experiment, the capability flags and the
structural dependencies of the unknowns (:func:`knowns`).

FMI 2.0 declares one ``ScalarVariable`` per element (structured names such as
``q[3]``, ``J[2,5]``, ``der(q[1])``) with value reference ``vr + k``.  FMI 3.0
declares arrays (``<Dimension start="6"/>``, row-major) with value reference
``vr`` and the independent variable ``time`` at value reference 0.  An FMI 3.0
array has a single ``unit`` attribute, so an array whose elements have
different units (``q``, ``q_cmd``, ``q_min``, ``q_max``, ``rate_max``,
``der(q)``, ``J``) gets none; its description lists the element units instead.
"""
from __future__ import annotations

import hashlib
import uuid
import xml.etree.ElementTree as ET
from typing import Iterable, Sequence

from .. import __version__
from ..errors import BuildError
from ..variables import VARIABLES, VR_TIME, Variable, by_name

#: ``modelIdentifier`` of both interfaces (and name of the shared library).
MODEL_IDENTIFIER = "SoftArm"

#: ``modelName`` and the model's one-line description.
MODEL_NAME = "SoftArm"
MODEL_DESCRIPTION = (
    "Soft inflatable tendon/pressure-driven arm on a planar mobile base: constant-curvature "
    "kinematics, exact Jacobian and first-order actuator dynamics with rate limits and ranges"
)

#: SI base-unit exponents of every unit the table may use (FMI ``<BaseUnit>``).
UNIT_BASE: dict[str, dict[str, int]] = {
    "1": {},
    "m": {"m": 1},
    "s": {"s": 1},
    "rad": {"rad": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "1/m": {"m": -1},
    "m/s": {"m": 1, "s": -1},
    "N/s": {"kg": 1, "m": 1, "s": -3},
    "Pa/s": {"kg": 1, "m": -1, "s": -3},
    "m/N": {"kg": -1, "s": 2},
    "m/Pa": {"kg": -1, "m": 2, "s": 2},
}
#: Attribute order of ``<BaseUnit>`` in the FMI schemas.
_BASE_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

#: Log categories the C code logs under (``SA_LOG_*`` in ``fmu_src/SoftArm/fmu_instance.h``).
LOG_CATEGORIES: tuple[tuple[str, str], ...] = (
    ("logEvents", "Log events and mode changes"),
    ("logStatusWarning", "Log warnings"),
    ("logStatusError", "Log errors (invalid arguments and values, illegal call sequence)"),
)

#: ``<DefaultExperiment>`` (the controller's sample time as communication step).
DEFAULT_EXPERIMENT = {"startTime": 0.0, "stopTime": 10.0, "tolerance": 1e-6, "stepSize": 0.02}

#: Name of the generating tool, written into both descriptions.
GENERATION_TOOL = f"softarm-fmu {__version__} (softarm_fmu.fmu.model_description)"

# --------------------------------------------------------------------------- dependencies
#: A known of an unknown: (variable name, 0-based element index).
Known = tuple[str, int]

_KINEMATIC_Q = (2, 3, 4, 5)       # f1, f2, f3, p: the arm's shape (not the base)
_BENDING_Q = (2, 3, 4)            # f1, f2, f3: the curvature vector k


def _bending_knowns() -> list[Known]:
    # k = (M_y, -M_x) / (E I), M from the tendon tensions at radius r, I = pi r^4 / 2
    return [("q", j) for j in _BENDING_Q] + [("r", 0), ("E", 0)]


def _shape_knowns() -> list[Known]:
    # tip / backbone / tangent depend on k and on l = l0 (1 + ((p - p0) A - sum f) / (E A))
    return [("q", j) for j in _KINEMATIC_Q] + [("r", 0), ("E", 0), ("p0", 0), ("l0", 0)]


def _actuator_knowns(j: int) -> list[Known]:
    # lag towards the clamped set-point, rate limit and range of actuator j
    return [("q", j), ("q_cmd", j), ("tau", j), ("rate_max", j), ("q_min", j), ("q_max", j)]


def knowns(v: Variable, k: int) -> list[Known]:
    """Structural dependencies of element ``k`` of the unknown ``v``.

    All the knowns an element may depend on: states, inputs and parameters
    (the parameters matter only in Initialization Mode).  The list follows
    docs/model.md#kinematics and #actuator-dynamics: the curvature vector depends on the tendon tensions,
    the length also on the pressure, the tip and the backbone translate with
    the base; the base columns of ``J`` and ``J_body`` are constant (1 or 0), and so is
    ``J_body`` at the base point; each actuator state
    derivative depends on its own actuator only.

    Parameters
    ----------
    v : Variable
        An output or a state derivative.
    k : int
        0-based row-major element index.

    Returns
    -------
    list of (str, int)
        Known variable names with 0-based element indices, without duplicates.

    Raises
    ------
    BuildError
        If ``v`` is not an unknown of the model structure or ``k`` is out of range.
    """
    if not 0 <= k < v.size:
        raise BuildError(f"element {k} of {v.name!r} out of range 0..{v.size - 1}")
    name = v.name
    if name == "q":
        out: list[Known] = [("q", k)]
    elif name in ("der(q)", "saturated"):
        out = _actuator_knowns(k)
    elif name == "kappa":
        out = _bending_knowns()
    elif name == "phi":
        # atan2(k_y, k_x): the positive factor 1 / (E I) and r cancel
        out = [("q", j) for j in _BENDING_Q]
    elif name in ("length", "t_tip"):
        out = _shape_knowns()
    elif name == "x_tip":
        out = ([("q", k)] if k < 2 else []) + _shape_knowns()
    elif name == "J":
        col = k % 6
        out = [] if col < 2 else _shape_knowns()
    elif name == "body":
        point, axis = divmod(k, 3)
        base = [("q", axis)] if axis < 2 else []
        out = base + (_shape_knowns() if point > 0 else [])
    elif name == "J_body":
        # as J, point by point: the base columns are constant (1 or 0), and so is
        # the whole of point 0 (the base, s = 0)
        point, col = k // (v.shape[1] * v.shape[2]), k % v.shape[2]
        out = [] if col < 2 or point == 0 else _shape_knowns()
    else:
        raise BuildError(
            f"variable {name!r} (causality {v.causality!r}) has no declared dependencies; "
            "expected an output or a state derivative"
        )
    return list(dict.fromkeys(out))


def unknowns() -> list[Variable]:
    """Variables that appear in the model structure as outputs or derivatives."""
    return [v for v in VARIABLES if v.causality == "output" or v.derivative_of is not None]


def _is_state_or_input(name: str) -> bool:
    v = by_name(name)
    return v.causality == "input" or any(d.derivative_of == name for d in VARIABLES)


def _is_initial_known(name: str) -> bool:
    """Known in Initialization Mode: input, independent variable or ``initial="exact"``."""
    v = by_name(name)
    return v.causality == "input" or _initial(v) == "exact"


def _initial(v: Variable) -> str | None:
    """Effective ``initial`` (explicit, else the FMI default for the combination)."""
    if v.initial is not None:
        return v.initial
    if v.causality == "parameter":
        return "exact"
    if v.causality == "input":
        return None
    return "calculated"


def initial_unknowns() -> list[Variable]:
    """Variables listed in ``InitialUnknowns`` / ``InitialUnknown``.

    FMI 2.0 section 2.2.8 (and FMI 3.0 section 2.4.8): outputs with
    ``initial`` approx or calculated, calculated parameters, and continuous
    states and state derivatives with ``initial`` approx or calculated.  The
    states ``q`` have ``initial="exact"`` and are therefore not listed.
    """
    states = {v.derivative_of for v in VARIABLES if v.derivative_of is not None}
    out = []
    for v in VARIABLES:
        init = _initial(v)
        if v.causality == "output" and init in ("approx", "calculated"):
            out.append(v)
        elif v.causality == "calculatedParameter":
            out.append(v)
        elif (v.derivative_of is not None or v.name in states) and init in ("approx", "calculated"):
            out.append(v)
    return out


# --------------------------------------------------------------------------- helpers
def _fmt(x: float) -> str:
    """Shortest round-trip decimal of ``x``."""
    return repr(float(x))


def _check_units() -> list[str]:
    """Units used by the table, in first-use order; every one must be defined."""
    used: list[str] = []
    for v in VARIABLES:
        if v.type != "Float64":
            continue
        for u in v.units:
            if u not in UNIT_BASE:
                raise BuildError(
                    f"variable {v.name!r} uses unit {u!r}, which has no SI definition; "
                    f"known units: {sorted(UNIT_BASE)}"
                )
            if u not in used:
                used.append(u)
    return used


def _unit_definitions(root: ET.Element, units: Iterable[str]) -> None:
    defs = ET.SubElement(root, "UnitDefinitions")
    for u in units:
        unit = ET.SubElement(defs, "Unit", name=u)
        exps = UNIT_BASE[u]
        ET.SubElement(unit, "BaseUnit", {k: str(exps[k]) for k in _BASE_ORDER if k in exps})


def _header(root: ET.Element) -> None:
    cats = ET.SubElement(root, "LogCategories")
    for name, desc in LOG_CATEGORIES:
        ET.SubElement(cats, "Category", name=name, description=desc)
    ET.SubElement(root, "DefaultExperiment", {k: _fmt(x) for k, x in DEFAULT_EXPERIMENT.items()})


def _serialise(root: ET.Element) -> str:
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _unit_note(v: Variable) -> str:
    """Description suffix for an array whose elements have different units."""
    if v.type != "Float64" or v.common_unit() is not None:
        return ""
    units = list(v.units)
    if len(v.shape) >= 2:  # the same units in every row (last index)
        cols = v.shape[-1]
        row = units[:cols]
        if all(units[i:i + cols] == row for i in range(0, len(units), cols)):
            return f" [no unit attribute: mixed units; each row: {', '.join(row)}]"
    return f" [no unit attribute: mixed units; elements: {', '.join(units)}]"


def instantiation_token(digest: str) -> str:
    """GUID / instantiation token ``{xxxxxxxx-...}`` derived from a hex content digest.

    Parameters
    ----------
    digest : str
        Hex digest (at least 32 hex digits) of the sources and the table.
    """
    try:
        raw = bytes.fromhex(digest[:32])
    except ValueError:
        raise BuildError(f"digest {digest!r} is not hexadecimal") from None
    if len(raw) != 16:
        raise BuildError(f"digest {digest!r} is shorter than 32 hex digits")
    return "{" + str(uuid.UUID(bytes=raw, version=5)) + "}"


#: Stands in for the token while a model description is rendered to derive its token.
TOKEN_PLACEHOLDER = "{00000000-0000-0000-0000-000000000000}"


def fmu_token(fmi_version: int | str, content_digest: str, sources: Sequence[str] = ()) -> str:
    """``guid`` (FMI 2.0) / ``instantiationToken`` (FMI 3.0) of one FMI version's FMU.

    The token is :func:`instantiation_token` of the SHA-256 over ``content_digest``
    (the sources, the variable table and the generator code) and the text of that
    version's ``modelDescription.xml`` rendered with :data:`TOKEN_PLACEHOLDER` in
    place of the token.  So the FMI 2.0 and 3.0 tokens differ (their descriptions
    differ), each is stable while neither input changes, and each changes when the
    sources or its model description change.  The C code does not check the token
    (``fmu_src/SoftArm/README.md``, Limitations), so nothing is compiled in.

    Parameters
    ----------
    fmi_version : int or str
        2 or 3.
    content_digest : str
        Hex content digest of the build (``softarm_fmu.fmu.build.content_digest``).
    sources : sequence of str
        C files listed in the FMI 2.0 ``<SourceFiles>`` (as passed to :func:`model_description`).
    """
    text = model_description(fmi_version, TOKEN_PLACEHOLDER, sources)
    h = hashlib.sha256()
    h.update(b"content\0" + content_digest.encode() + b"\0")
    h.update(b"modelDescription\0" + text.encode("utf-8") + b"\0")
    return instantiation_token(h.hexdigest())


# --------------------------------------------------------------------------- FMI 2.0
def fmi2_scalar_names() -> list[str]:
    """Names of the FMI 2.0 scalar variables in ``ModelVariables`` order (index = position + 1)."""
    return [n for v in VARIABLES for n in v.element_names()]


def fmi2_index() -> dict[tuple[str, int], int]:
    """1-based FMI 2.0 ``ScalarVariable`` index of (variable name, element)."""
    out: dict[tuple[str, int], int] = {}
    i = 1
    for v in VARIABLES:
        for k in range(v.size):
            out[(v.name, k)] = i
            i += 1
    return out


def _fmi2_interfaces(root: ET.Element, sources: Sequence[str]) -> None:
    common = {
        "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": "true",
    }
    me = ET.SubElement(root, "ModelExchange", modelIdentifier=MODEL_IDENTIFIER,
                       completedIntegratorStepNotNeeded="false", **common)
    cs = ET.SubElement(root, "CoSimulation", modelIdentifier=MODEL_IDENTIFIER,
                       canHandleVariableCommunicationStepSize="true", **common)
    for iface in (me, cs):
        if sources:
            files = ET.SubElement(iface, "SourceFiles")
            for s in sources:
                ET.SubElement(files, "File", name=s)


def _bounds(v: Variable) -> dict[str, str]:
    """``min`` / ``max`` attributes of a variable's declared bounds (none where not declared)."""
    return {k: _fmt(x) for k, x in (("min", v.min), ("max", v.max)) if x is not None}


def _fmi2_variables(root: ET.Element, index: dict[tuple[str, int], int]) -> None:
    mv = ET.SubElement(root, "ModelVariables")
    for v in VARIABLES:
        for k, name in enumerate(v.element_names()):
            attrs = {"name": name, "valueReference": str(v.vr + k), "description": v.description,
                     "causality": v.causality, "variability": v.variability}
            if v.initial is not None:
                attrs["initial"] = v.initial
            sv = ET.SubElement(mv, "ScalarVariable", attrs)
            if v.type == "Float64":
                t = {"unit": v.units[k]}
                if v.derivative_of is not None:
                    t["derivative"] = str(index[(v.derivative_of, k)])
                if v.start is not None:
                    t["start"] = _fmt(v.start[k])
                t.update(_bounds(v))
                ET.SubElement(sv, "Real", t)
            elif v.type == "Boolean":
                t = {}
                if v.start is not None:
                    t["start"] = "true" if v.start[k] else "false"
                ET.SubElement(sv, "Boolean", t)
            else:  # pragma: no cover - the table has only these two types
                raise BuildError(f"variable {v.name!r} has unsupported type {v.type!r}")


def _fmi2_unknown(parent: ET.Element, idx: int, deps: Iterable[int]) -> None:
    ET.SubElement(parent, "Unknown", index=str(idx),
                  dependencies=" ".join(str(d) for d in sorted(set(deps))))


def _fmi2_structure(root: ET.Element, index: dict[tuple[str, int], int]) -> None:
    ms = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(ms, "Outputs")
    for v in VARIABLES:
        if v.causality == "output":
            for k in range(v.size):
                deps = [index[kn] for kn in knowns(v, k) if _is_state_or_input(kn[0])]
                _fmi2_unknown(outputs, index[(v.name, k)], deps)
    ders = ET.SubElement(ms, "Derivatives")
    for v in VARIABLES:
        if v.derivative_of is not None:
            for k in range(v.size):
                deps = [index[kn] for kn in knowns(v, k) if _is_state_or_input(kn[0])]
                _fmi2_unknown(ders, index[(v.name, k)], deps)
    inits = ET.SubElement(ms, "InitialUnknowns")
    for v in initial_unknowns():  # VARIABLES order = ScalarVariable index order
        for k in range(v.size):
            deps = [index[kn] for kn in knowns(v, k) if _is_initial_known(kn[0])]
            _fmi2_unknown(inits, index[(v.name, k)], deps)


def fmi2_model_description(token: str, sources: Sequence[str] = ()) -> str:
    """Text of the FMI 2.0 ``modelDescription.xml``.

    Parameters
    ----------
    token : str
        The ``guid`` (see :func:`fmu_token`).
    sources : sequence of str
        C files (relative to ``sources/``) listed in ``<SourceFiles>`` of both interfaces.
    """
    units = _check_units()
    index = fmi2_index()
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": MODEL_NAME, "guid": token,
        "description": MODEL_DESCRIPTION, "generationTool": GENERATION_TOOL,
        "variableNamingConvention": "structured", "numberOfEventIndicators": "0",
    })
    _fmi2_interfaces(root, sources)
    _unit_definitions(root, units)
    _header(root)
    _fmi2_variables(root, index)
    _fmi2_structure(root, index)
    return _serialise(root)


# --------------------------------------------------------------------------- FMI 3.0
def _fmi3_interfaces(root: ET.Element) -> None:
    common = {
        "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true",
        "providesDirectionalDerivatives": "true",
        # fmi3GetAdjointDerivative: sensitivity = (d unknowns / d knowns)^T seed, analytic
        "providesAdjointDerivatives": "true",
    }
    ET.SubElement(root, "ModelExchange", modelIdentifier=MODEL_IDENTIFIER,
                  needsCompletedIntegratorStep="true", **common)
    ET.SubElement(root, "CoSimulation", modelIdentifier=MODEL_IDENTIFIER,
                  canHandleVariableCommunicationStepSize="true", **common)


def _fmi3_variables(root: ET.Element) -> None:
    mv = ET.SubElement(root, "ModelVariables")
    ET.SubElement(mv, "Float64", name="time", valueReference=str(VR_TIME),
                  description="simulation time", causality="independent",
                  variability="continuous", unit="s")
    for v in VARIABLES:
        attrs = {"name": v.name, "valueReference": str(v.vr),
                 "description": v.description + _unit_note(v),
                 "causality": v.causality, "variability": v.variability}
        if v.initial is not None:
            attrs["initial"] = v.initial
        if v.type == "Float64":
            unit = v.common_unit()
            if unit is not None:
                attrs["unit"] = unit
            if v.derivative_of is not None:
                attrs["derivative"] = str(by_name(v.derivative_of).vr)
            if v.start is not None:
                attrs["start"] = " ".join(_fmt(x) for x in v.start)
            attrs.update(_bounds(v))
        elif v.type == "Boolean":
            if v.start is not None:
                attrs["start"] = " ".join("true" if x else "false" for x in v.start)
        else:  # pragma: no cover
            raise BuildError(f"variable {v.name!r} has unsupported type {v.type!r}")
        el = ET.SubElement(mv, v.type, attrs)
        for d in v.shape:
            ET.SubElement(el, "Dimension", start=str(d))


def _fmi3_deps(v: Variable, keep) -> str:
    names = dict.fromkeys(kn[0] for k in range(v.size) for kn in knowns(v, k) if keep(kn[0]))
    return " ".join(str(r) for r in sorted(by_name(n).vr for n in names))


def _fmi3_structure(root: ET.Element) -> None:
    ms = ET.SubElement(root, "ModelStructure")
    for v in VARIABLES:
        if v.causality == "output":
            ET.SubElement(ms, "Output", valueReference=str(v.vr),
                          dependencies=_fmi3_deps(v, _is_state_or_input))
    for v in VARIABLES:
        if v.derivative_of is not None:
            ET.SubElement(ms, "ContinuousStateDerivative", valueReference=str(v.vr),
                          dependencies=_fmi3_deps(v, _is_state_or_input))
    for v in initial_unknowns():
        ET.SubElement(ms, "InitialUnknown", valueReference=str(v.vr),
                      dependencies=_fmi3_deps(v, _is_initial_known))


def fmi3_model_description(token: str) -> str:
    """Text of the FMI 3.0 ``modelDescription.xml``.

    Parameters
    ----------
    token : str
        The ``instantiationToken`` (see :func:`fmu_token`).
    """
    units = _check_units()
    if "s" not in units:
        units.append("s")  # unit of the independent variable
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": MODEL_NAME, "instantiationToken": token,
        "description": MODEL_DESCRIPTION, "generationTool": GENERATION_TOOL,
        "variableNamingConvention": "structured",
    })
    _fmi3_interfaces(root)
    _unit_definitions(root, units)
    _header(root)
    _fmi3_variables(root)
    _fmi3_structure(root)
    return _serialise(root)


def build_description(sources: Sequence[str], include_dirs: Sequence[str] = (),
                      definitions: Sequence[tuple[str, str | None]] = (),
                      compiler_options: str = "-std=c99") -> str:
    """Text of the FMI 3.0 ``sources/buildDescription.xml``.

    Parameters
    ----------
    sources : sequence of str
        C files relative to ``sources/``.
    include_dirs : sequence of str
        Include directories relative to ``sources/`` (``sources/`` itself is implied).
    definitions : sequence of (str, str or None)
        Preprocessor definitions.
    compiler_options : str
        Options for gcc/clang (the ``compilerOptions`` of the source file set).
    """
    if not sources:
        raise BuildError("buildDescription.xml needs at least one source file; got none")
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    bc = ET.SubElement(root, "BuildConfiguration", modelIdentifier=MODEL_IDENTIFIER,
                       description="Shared library of the SoftArm FMU from its C99 sources "
                                   "(FMI headers from the importing tool)")
    fs = ET.SubElement(bc, "SourceFileSet", language="C99", compiler="gcc",
                       compilerOptions=compiler_options)
    for s in sources:
        ET.SubElement(fs, "SourceFile", name=s)
    for name, value in definitions:
        ET.SubElement(fs, "PreprocessorDefinition", {"name": name, **({} if value is None else {"value": value})})
    for d in include_dirs:
        ET.SubElement(fs, "IncludeDirectory", name=d)
    ET.SubElement(bc, "Library", name="m", description="C math library")
    return _serialise(root)


def model_description(fmi_version: int | str, token: str, sources: Sequence[str] = ()) -> str:
    """``modelDescription.xml`` for ``fmi_version`` 2 or 3 (``sources`` only used by FMI 2.0)."""
    v = str(fmi_version).split(".")[0]
    if v == "2":
        return fmi2_model_description(token, sources)
    if v == "3":
        return fmi3_model_description(token)
    raise BuildError(f"unsupported FMI version {fmi_version!r}; expected 2 or 3")


__all__ = [
    "DEFAULT_EXPERIMENT", "LOG_CATEGORIES", "MODEL_IDENTIFIER", "TOKEN_PLACEHOLDER", "UNIT_BASE",
    "build_description", "fmi2_index", "fmi2_model_description", "fmi2_scalar_names",
    "fmi3_model_description", "fmu_token", "initial_unknowns", "instantiation_token", "knowns",
    "model_description", "unknowns",
]
