"""The FMI importer: FMU files, instances per FMI version, readers and writers.

Owns: reading and extracting FMUs (:mod:`.description`, :mod:`.extract`), variable
names (:mod:`.names`), parameter assignments (:mod:`.params`), Co-Simulation instances
(:mod:`.instance`), fast transfers (:mod:`.transfer`), one communication step in one call
(:mod:`.exchange`, a compiled kernel), log routing (:mod:`.logging`), Model Exchange
instances (:mod:`.me`).  Nothing here is specific to the SoftArm model.

May import: the bottom layer (:mod:`softarm_fmu.errors`, :mod:`softarm_fmu.resources`,
:mod:`softarm_fmu.kernel_build`) and FMPy.  Imported by: sim, studies, analysis, fmu.validate.
"""
from __future__ import annotations

from .description import FMUFile, VarRef, load_fmu
from .instance import FMU2Instance, FMU3Instance, FMUInstance, instantiate
from .names import parse_element_name
from .transfer import Float64Reader, Float64Writer

__all__ = ["FMUFile", "VarRef", "load_fmu", "FMUInstance", "FMU2Instance", "FMU3Instance", "instantiate",
           "parse_element_name", "Float64Reader", "Float64Writer"]
