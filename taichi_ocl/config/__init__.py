"""Typed, documented, validated configuration (TOML).

A *run file* combines a *line file* (the catenary), one or more *pantograph
files*, a train speed and the solver settings. Every value is checked on load;
an error names the file, the key, the value, what was expected and the unit.

Each dataclass field documents itself through :func:`param`; ``config_doc`` renders that
documentation (``taichi-ocl config-doc``, ``docs/configuration.md``).

By domain: ``schema`` (fields, conversion, errors), ``line`` (the catenary), ``pantograph``,
``run`` (trains, solver, output, analysis), ``case`` (the resolved case and its joint checks),
``files`` (reading files, bundled names, overrides).
"""

from .case import Case, assemble_case, check_case
from .files import (
                    BUNDLED,
                    CASE_PARTS,
                    MAX_SECTIONS,
                    _read_toml,
                    _resolve,
                    build_case,
                    case_key,
                    find_run_file,
                    flatten,
                    line_from_table,
                    load_case,
                    load_line,
                    load_pantograph,
                    merge,
                    set_key,
                    shown_source,
)
from .line import (
                    DampingConfig,
                    DropperConfig,
                    Line,
                    StitchWireConfig,
                    SupportConfig,
                    TensionSection,
                    WireConfig,
)
from .pantograph import PantographConfig
from .run import (
                    AnalysisConfig,
                    ContactConfig,
                    IrregularityConfig,
                    LoadConfig,
                    OutputConfig,
                    PantographPlacement,
                    PointRequest,
                    RunConfig,
                    SolverConfig,
                    TrainConfig,
)
from .schema import ConfigError, InputError, _convert, _fail, from_table, param, to_dict

__all__ = ["BUNDLED", "CASE_PARTS", "MAX_SECTIONS", "AnalysisConfig", "Case", "ConfigError",
           "ContactConfig", "IrregularityConfig", "DampingConfig", "DropperConfig", "InputError", "Line",
           "LoadConfig", "OutputConfig", "PantographConfig", "PantographPlacement",
           "PointRequest", "RunConfig", "TensionSection", "SolverConfig", "StitchWireConfig", "SupportConfig",
           "TrainConfig", "WireConfig", "_convert", "_fail", "_read_toml", "_resolve",
           "assemble_case", "build_case", "case_key", "check_case", "find_run_file", "flatten",
           "from_table", "line_from_table", "load_case", "load_line", "load_pantograph", "merge",
           "param", "set_key", "to_dict", "shown_source"]
