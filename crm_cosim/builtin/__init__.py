"""The built-in FMUs: their registry and builders (:mod:`.registry`) and the plate flow
solver they package (:mod:`.plate`).  ``built_in_fmu("lorenz")`` gives a ready ``.fmu``."""

from crm_cosim.builtin.registry import (
    BuiltInFMU,
    built_in_fmu,
    fmu_build_dir,
    fmu_path,
    fmu_source_dir,
    fmu_sources_root,
    get_fmu_spec,
    is_stale,
    register_fmu,
    registered_fmus,
)

__all__ = ["BuiltInFMU", "built_in_fmu", "fmu_build_dir", "fmu_path", "fmu_source_dir",
           "fmu_sources_root", "get_fmu_spec", "is_stale", "register_fmu", "registered_fmus"]
