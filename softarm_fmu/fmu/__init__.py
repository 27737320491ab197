"""Making the plant FMU: code and model-description generation, build, validation.

Owns: generation of the C value references (:mod:`.codegen`) and of the FMI 2.0 / 3.0
model descriptions (:mod:`.model_description`) from :mod:`softarm_fmu.variables`, the
README's variable table (:mod:`.readme_table`), compiling and zipping the FMUs
(:mod:`.build`), and checking them with tools we did not write (:mod:`.validate`).

May import: the bottom layer and :mod:`softarm_fmu.fmi` (validation reads FMUs back).
"""
