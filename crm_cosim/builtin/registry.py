"""The built-in FMUs: a registry of builders, building from the shipped sources on demand.

Each built-in FMU has its sources under ``fmus/<name>/`` (shipped with the package as
``crm_cosim.fmu_sources``) and a builder function that turns them into ``.fmu`` files.
`built_in_fmu` returns the path of a built FMU and (re)builds it first when it is
missing or older than any of its sources.

Where built FMUs go:

* ``$CRM_COSIM_FMU_DIR/<name>/`` when that environment variable is set;
* ``fmus/<name>/build/`` when its sources are in a writable source checkout of
  crm-cosim (``fmus/<name>/`` or a package such as ``crm_cosim/plate/``);
* otherwise the ``fmus/<name>/`` folder of `crm_cosim.toolchain.cache_dir` (default
  ``~/.cache/crm-cosim/fmus/<name>/``; ``%LOCALAPPDATA%\\crm-cosim\\fmus`` on Windows).

C FMUs are compiled by calling the C compiler directly (``$CC``, else ``cc``, ``gcc`` or
``clang``); when there is none but CMake is present (e.g. MSVC on Windows), CMake is used
with the FMU's ``CMakeLists.txt``.  ``CRM_COSIM_FMU_BUILD_TOOL=cmake`` (or ``cc``) forces one
of them.  The FMI headers are the ones FMPy ships (``fmpy/c-code``).

Where the builders come from:

* ``lorenz`` (C, compiled) registers here, with `register_fmu`;
* every other FMU registers as a plugin: an entry point in the group ``crm_cosim.fmus``
  (`ENTRY_POINT_GROUP`) of any installed distribution, named after the FMU and naming its
  [`BuiltInFMU`][crm_cosim.builtin.registry.BuiltInFMU] (``plate = "crm_cosim.plate.build:FMU"`` in
  crm-cosim's own ``pyproject.toml``: the plate case study of `crm_cosim.plate`, packed with
  PythonFMU).  An entry point is loaded when its name is first asked for
  ([`get_fmu_spec`][crm_cosim.builtin.registry.get_fmu_spec]), so the registry imports no plugin by
  name and listing the names imports none.  A name registered with `register_fmu` wins over an entry
  point.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cache
from importlib import metadata
from pathlib import Path

from crm_cosim import toolchain
from crm_cosim.errors import FMUBuildError, UsageError

Builder = Callable[["BuiltInFMU", str, Path], None]
"""Builds ``spec`` for an FMI version (``"2.0"`` or ``"3.0"``) into the given ``.fmu`` path."""


@dataclass(frozen=True)
class BuiltInFMU:
    """One built-in FMU: where its sources are and how to build it.

    The FMU is rebuilt when any file of
    [`source_files`][crm_cosim.builtin.registry.BuiltInFMU.source_files] is newer.

    Args:
        name: the name a scenario's ``fmu`` key uses (``"lorenz"``).
        description: one line for ``crm-cosim fmu info``.
        source_dir: the folder of its sources.
        kinds: each FMI version offered (``"2.0"``, ``"3.0"``) and the interface kinds of that
            version (``("CS", "ME")``).
        builder: ``builder(spec, fmi_version, target)`` writes the ``.fmu`` file ``target``.
        extra_sources: further files whose change triggers a rebuild.
        isolation: the plant's default ``isolation`` in a scenario (``"none"``: in the run's
            process; ``"process"``: in a worker process).
    """

    name: str
    description: str
    source_dir: Path
    kinds: dict[str, tuple[str, ...]]
    builder: Builder
    extra_sources: tuple[Path, ...] = field(default=())
    isolation: str = "none"

    def source_files(self) -> list[Path]:
        """Every file whose change requires a rebuild (sources, descriptions, builder)."""
        files = [
            path
            for path in self.source_dir.rglob("*")
            if path.is_file() and "build" not in path.relative_to(self.source_dir).parts
            and "__pycache__" not in path.parts
        ]
        return sorted(files) + list(self.extra_sources)


_REGISTRY: dict[str, BuiltInFMU] = {}

ENTRY_POINT_GROUP = "crm_cosim.fmus"
"""The entry-point group in which installed distributions register FMUs: each entry point
is named after its FMU and refers to its [`BuiltInFMU`][crm_cosim.builtin.registry.BuiltInFMU]."""


def register_fmu(spec: BuiltInFMU, replace: bool = False) -> None:
    """Add a built-in FMU to the registry (``replace=True`` to override an existing one)."""
    if spec.name in _REGISTRY and not replace:
        raise ValueError(f"a built-in FMU named {spec.name!r} is already registered")
    _REGISTRY[spec.name] = spec


@cache
def plugin_entry_points() -> dict[str, metadata.EntryPoint]:
    """The installed distributions' entry points of `ENTRY_POINT_GROUP` by name (read
    once per process: ``plugin_entry_points.cache_clear()`` reads them again)."""
    found: dict[str, metadata.EntryPoint] = {}
    for entry in metadata.entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(entry.name, entry)  # the first distribution on sys.path wins
    return found


def registered_fmus() -> tuple[str, ...]:
    """Names of the built-in FMUs: those registered here and those of the entry points
    (none of which is loaded for this)."""
    return tuple(sorted(set(_REGISTRY) | set(plugin_entry_points())))


def _load_plugin(entry: metadata.EntryPoint) -> BuiltInFMU:
    """Load an entry point of `ENTRY_POINT_GROUP` and register its FMU."""
    where = f"entry point {entry.name} = {entry.value!r} ({ENTRY_POINT_GROUP})"
    try:
        spec = entry.load()
    except Exception as error:  # a broken plugin: any import-time error, in one line
        raise FMUBuildError(f"the FMU plugin {where} cannot be loaded: "
                            f"{type(error).__name__}: {error}") from None
    if not isinstance(spec, BuiltInFMU) or spec.name != entry.name:
        raise FMUBuildError(f"the FMU plugin {where} must refer to a BuiltInFMU named "
                            f"{entry.name!r}, not {spec!r:.80}")
    register_fmu(spec)
    return spec


def get_fmu_spec(name: str) -> BuiltInFMU:
    """The registry entry for ``name`` (loading its entry point on first use); a one-line
    error listing the known names otherwise."""
    if name in _REGISTRY:
        return _REGISTRY[name]
    entry = plugin_entry_points().get(name)
    if entry is not None:
        return _load_plugin(entry)
    known = ", ".join(registered_fmus()) or "(none)"
    raise UsageError(f"no built-in FMU named {name!r}; built-in FMUs: {known} (plugins "
                     f"register in the entry-point group {ENTRY_POINT_GROUP!r} of an "
                     "installed distribution)")


# ---- locations ------------------------------------------------------------------------

_PACKAGE_DIR = Path(__file__).resolve().parents[1]  # crm_cosim/


def fmu_sources_root() -> Path:
    """The folder holding ``<name>/`` source folders: the checkout's ``fmus/`` when running
    from a source tree, else the copy installed as ``crm_cosim/fmu_sources``."""
    checkout = _PACKAGE_DIR.parent / "fmus"
    if checkout.is_dir() and (_PACKAGE_DIR.parent / "pyproject.toml").is_file():
        return checkout
    return _PACKAGE_DIR / "fmu_sources"


def fmu_source_dir(name: str) -> Path:
    """The source folder of the built-in FMU ``name`` (``fmus/<name>``)."""
    return fmu_sources_root() / name


def fmu_build_dir(name: str) -> Path:
    """Where the built FMUs of ``name`` are written (see the module docstring)."""
    override = os.environ.get("CRM_COSIM_FMU_DIR")
    if override:
        return Path(override).expanduser() / name
    source = get_fmu_spec(name).source_dir.resolve()
    checkout = _PACKAGE_DIR.parent
    builds = checkout / "fmus"
    if (checkout / "pyproject.toml").is_file() and source.is_relative_to(checkout) \
            and source.is_dir() and builds.is_dir() and os.access(builds, os.W_OK):
        return builds / name / "build"
    return toolchain.cache_dir("fmus", name)


def _normalise_version(fmi_version: str | int | float) -> str:
    text = str(fmi_version).strip()
    versions = {"2": "2.0", "2.0": "2.0", "3": "3.0", "3.0": "3.0"}
    if text not in versions:
        raise UsageError(f"unsupported FMI version {fmi_version!r}; use 2.0 or 3.0")
    return versions[text]


def fmu_path(name: str, fmi_version: str = "2.0") -> Path:
    """Path of the built FMU ``name`` for ``fmi_version`` (whether or not it exists yet)."""
    version = _normalise_version(fmi_version)
    return fmu_build_dir(name) / f"{name}-fmi{version[0]}.fmu"


def is_stale(name: str, fmi_version: str = "2.0") -> bool:
    """True when the built FMU is missing or older than one of its sources."""
    target = fmu_path(name, fmi_version)
    if not target.is_file():
        return True
    built = target.stat().st_mtime
    return any(path.stat().st_mtime > built for path in get_fmu_spec(name).source_files())


def built_in_fmu(name: str, fmi_version: str = "2.0", kind: str | None = None,
                 force: bool = False) -> Path:
    """Path of the built-in FMU ``name`` for ``fmi_version``, building it when missing or
    older than its sources (or when ``force``).

    ``kind`` (``"CS"`` or ``"ME"``) only checks that the FMU offers that interface.
    Raises [`FMUBuildError`][crm_cosim.errors.FMUBuildError] when it cannot be built.
    """
    spec = get_fmu_spec(name)
    version = _normalise_version(fmi_version)
    if version not in spec.kinds:
        offered = ", ".join(sorted(spec.kinds))
        raise UsageError(f"the built-in FMU {name!r} is not available for FMI {version}; "
                         f"available: FMI {offered}")
    if kind is not None:
        kind_upper = kind.upper()
        if kind_upper not in spec.kinds[version]:
            offered = ", ".join(spec.kinds[version])
            raise UsageError(f"the built-in FMU {name!r} for FMI {version} offers {offered}, "
                             f"not {kind}")
    target = fmu_path(name, version)
    if force or is_stale(name, version):
        _build(spec, version, target)
    return target


def _build(spec: BuiltInFMU, version: str, target: Path) -> None:
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise FMUBuildError(f"cannot create the FMU build folder {target.parent}: "
                            f"{error.strerror}; set CRM_COSIM_FMU_DIR to a writable "
                            "folder") from None
    # build next to the target and rename: concurrent builders never see a partial file
    handle, partial_name = tempfile.mkstemp(suffix=".fmu.partial", dir=target.parent)
    os.close(handle)
    partial = Path(partial_name)
    try:
        spec.builder(spec, version, partial)
        os.replace(partial, target)
    finally:
        partial.unlink(missing_ok=True)


# ---- building C FMUs ------------------------------------------------------------------


def fmi_headers_dir() -> Path:
    """The FMI 2.0/3.0 C headers shipped with FMPy."""
    import fmpy

    headers = Path(fmpy.__file__).parent / "c-code"
    if not (headers / "fmi2Functions.h").is_file():
        raise FMUBuildError(f"the FMI headers are missing from the FMPy installation "
                            f"({headers}); reinstall fmpy")
    return headers


def _platform_dir(version: str) -> str:
    import fmpy

    return fmpy.platform if version == "2.0" else fmpy.platform_tuple


def _shared_library_suffix() -> str:
    import fmpy

    return fmpy.sharedLibraryExtension


_INSTALL_HINT = ("install a C compiler (Debian/Ubuntu: `apt-get install gcc`; macOS: "
                 "`xcode-select --install`; Windows: Visual Studio Build Tools and CMake) "
                 "or set CC")


def _first_error_line(output: str) -> str:
    lines = [line.strip() for line in output.splitlines() if line.strip()]
    for line in lines:
        if "error" in line.lower():
            return line
    return lines[-1] if lines else "(no output)"


def _run(command: Sequence[str], what: str, cwd: Path | None = None) -> None:
    try:
        result = subprocess.run(list(command), cwd=cwd, capture_output=True, text=True,
                                check=False)
    except OSError as error:
        raise FMUBuildError(f"{what}: cannot run {command[0]}: {error.strerror}") from None
    if result.returncode != 0:
        detail = _first_error_line(result.stderr + "\n" + result.stdout)
        raise FMUBuildError(f"{what} failed (exit code {result.returncode}): {detail}")


def compile_shared_library(name: str, sources: Sequence[Path], include_dirs: Sequence[Path],
                           output: Path, cmake_dir: Path | None = None,
                           cmake_options: dict[str, str] | None = None) -> None:
    """Compile C ``sources`` into the shared library ``output``.

    Uses the C compiler directly, or CMake over ``cmake_dir`` (a folder with a
    ``CMakeLists.txt`` building a target named ``name``) when no compiler can be called
    directly or ``CRM_COSIM_FMU_BUILD_TOOL=cmake``.
    """
    tool = os.environ.get("CRM_COSIM_FMU_BUILD_TOOL", "").strip().lower()
    if tool not in ("", "cc", "cmake"):
        raise FMUBuildError(f"CRM_COSIM_FMU_BUILD_TOOL must be 'cc' or 'cmake', got {tool!r}")
    compiler = toolchain.c_compiler() if tool != "cmake" else None
    output.parent.mkdir(parents=True, exist_ok=True)
    if compiler is not None:
        command = [*compiler, "-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden"]
        for include in include_dirs:
            command += ["-I", str(include)]
        command += ["-o", str(output), *map(str, sources), "-lm"]
        _run(command, f"compiling the built-in FMU {name!r}")
        return
    cmake = shutil.which("cmake")
    if cmake is None or cmake_dir is None:
        if tool == "cmake":
            raise FMUBuildError(f"cannot build the built-in FMU {name!r}: "
                                "CRM_COSIM_FMU_BUILD_TOOL=cmake but cmake is not on PATH")
        raise FMUBuildError(f"cannot build the built-in FMU {name!r}: no C compiler found "
                            f"(looked for $CC, cc, gcc, clang, cmake); {_INSTALL_HINT}")
    with tempfile.TemporaryDirectory(prefix=f"crm-cosim-{name}-cmake-") as work:
        options = [f"-D{key}={value}" for key, value in (cmake_options or {}).items()]
        _run([cmake, "-S", str(cmake_dir), "-B", work, "-DCMAKE_BUILD_TYPE=Release",
              *options], f"configuring the built-in FMU {name!r} with CMake")
        _run([cmake, "--build", work, "--config", "Release"],
             f"building the built-in FMU {name!r} with CMake")
        suffix = _shared_library_suffix()
        built = [path for path in Path(work).rglob(f"{name}{suffix}") if path.is_file()]
        if not built:
            raise FMUBuildError(f"CMake built no {name}{suffix} for the built-in FMU {name!r}")
        shutil.copy2(built[0], output)


def _zip_folder(folder: Path, target: Path) -> None:
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                archive.write(path, path.relative_to(folder).as_posix())


def _build_lorenz(spec: BuiltInFMU, version: str, target: Path) -> None:
    """Compile the Lorenz sources for ``version`` and pack modelDescription, binary and
    sources into ``target``."""
    major = version[0]
    source = spec.source_dir
    c_files = [source / "src" / "lorenz.c", source / "src" / f"fmi{major}_lorenz.c"]
    with tempfile.TemporaryDirectory(prefix="crm-cosim-lorenz-") as work:
        stage = Path(work) / "fmu"
        (stage / "sources").mkdir(parents=True)
        shutil.copy2(source / f"modelDescription.fmi{major}.xml", stage / "modelDescription.xml")
        for path in (*c_files, source / "src" / "lorenz.h"):
            shutil.copy2(path, stage / "sources" / path.name)
        if major == "3":
            shutil.copy2(source / "buildDescription.fmi3.xml",
                         stage / "sources" / "buildDescription.xml")
        library = stage / "binaries" / _platform_dir(version) / f"lorenz{_shared_library_suffix()}"
        compile_shared_library("lorenz", c_files, [source / "src", fmi_headers_dir()], library,
                               cmake_dir=source,
                               cmake_options={"FMI_VERSION": major,
                                              "FMI_HEADERS_DIR": fmi_headers_dir().as_posix()})
        _zip_folder(stage, target)


register_fmu(BuiltInFMU(
    name="lorenz",
    description="forced Lorenz system (C; FMI 2.0 and 3.0, CS+ME; RK4 inside CS)",
    source_dir=fmu_source_dir("lorenz"),
    kinds={"2.0": ("CS", "ME"), "3.0": ("CS", "ME")},
    builder=_build_lorenz,
    extra_sources=(Path(__file__).resolve(),),
))


# ---- command-line entry points ------------------------------------------------------
