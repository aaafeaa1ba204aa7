"""The built-in FMUs: their registry and builders (`registry`): ``lorenz`` and the
plugins of the ``crm_cosim.fmus`` entry-point group (the plate case study,
`crm_cosim.plate`, is one).  ``built_in_fmu("lorenz")`` gives a ready ``.fmu``."""

from crm_cosim.builtin.registry import (
    ENTRY_POINT_GROUP,
    BuiltInFMU,
    built_in_fmu,
    fmu_build_dir,
    fmu_path,
    fmu_source_dir,
    fmu_sources_root,
    get_fmu_spec,
    is_stale,
    plugin_entry_points,
    register_fmu,
    registered_fmus,
)

__all__ = ["ENTRY_POINT_GROUP", "BuiltInFMU", "built_in_fmu", "fmu_build_dir", "fmu_path",
           "fmu_source_dir", "fmu_sources_root", "get_fmu_spec", "is_stale",
           "plugin_entry_points", "register_fmu", "registered_fmus"]
