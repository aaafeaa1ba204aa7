"""What ships with the package besides the built-in FMUs: the scenarios and the recorded logs.

The scenarios' source is the checkout's top-level ``scenarios/`` folder (scenario files, and
sweep files under ``sweeps/``); a wheel carries it as ``crm_cosim/scenarios`` (``setup.py``
maps the one onto the other), so ``crm-cosim scenarios`` lists them and ``crm-cosim run
NAME`` finds one by name after a plain ``pip install``.  A shipped scenario names its FMU by
its built-in name (``fmu = "lorenz"``) and a shipped log by its name (``replay =
"plate_force_log"``), so a copy runs from any folder.
"""

from __future__ import annotations

import dataclasses
import shutil
import tomllib
from pathlib import Path

from crm_cosim.errors import UsageError

_PACKAGE_DIR = Path(__file__).resolve().parents[1]  # crm_cosim/

#: the logs shipped as package data, by the name a scenario's ``replay`` key may give
SHIPPED_LOGS: dict[str, Path] = {
    "plate_force_log": _PACKAGE_DIR / "plate" / "data" / "plate_force_log.csv",
}

#: the sweep files' folder inside the scenarios' folder
SWEEPS = "sweeps"


@dataclasses.dataclass(frozen=True)
class ShippedScenario:
    """One shipped scenario or sweep file.

    Args:
        name: its ``name`` key (a sweep: ``sweeps/<file stem>``), the name ``run`` finds.
        description: its ``description`` key, one line.
        path: the file.
    """

    name: str
    description: str
    path: Path


def shipped_log(name: str) -> Path | None:
    """The shipped log a scenario's ``replay`` names (``"plate_force_log"``), else ``None``."""
    return SHIPPED_LOGS.get(name)


def scenarios_root() -> Path:
    """The folder of the shipped scenarios: the checkout's ``scenarios/`` when running from a
    source tree, else the copy installed as ``crm_cosim/scenarios``."""
    checkout = _PACKAGE_DIR.parent / "scenarios"
    if checkout.is_dir() and (_PACKAGE_DIR.parent / "pyproject.toml").is_file():
        return checkout
    return _PACKAGE_DIR / "scenarios"


def _read(path: Path, name: str) -> ShippedScenario:
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        document = {}
    description = " ".join(str(document.get("description", "")).split())
    return ShippedScenario(name, description, path)


def shipped_scenarios() -> list[ShippedScenario]:
    """The shipped scenario files, by name (the ``name`` key, else the file stem)."""
    found = []
    for path in sorted(scenarios_root().glob("*.toml")):
        try:
            name = tomllib.loads(path.read_text(encoding="utf-8")).get("name") or path.stem
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            name = path.stem
        found.append(_read(path, str(name)))
    return sorted(found, key=lambda scenario: scenario.name)


def shipped_sweeps() -> list[ShippedScenario]:
    """The shipped sweep files, named ``sweeps/<file stem>``."""
    return [_read(path, f"{SWEEPS}/{path.stem}")
            for path in sorted((scenarios_root() / SWEEPS).glob("*.toml"))]


def find_shipped_scenario(name: str, *, sweeps: bool = False) -> Path | None:
    """The file of the shipped scenario called ``name`` (its name or file stem, with or
    without ``.toml``), else ``None``; with ``sweeps`` also a sweep's (``sweeps/<stem>``)."""
    wanted = name.removesuffix(".toml")
    for scenario in shipped_scenarios():
        if wanted in (scenario.name, scenario.path.stem):
            return scenario.path
    for sweep in shipped_sweeps() if sweeps else ():
        if wanted == sweep.name:
            return sweep.path
    return None


def copy_shipped(name: str, folder: str | Path, *, overwrite: bool = False) -> list[Path]:
    """Copy one shipped scenario or sweep (``name``), or all of them (``"all"``: the folder's
    layout kept, so a sweep's ``base = "../x.toml"`` still finds its scenario), into
    ``folder``; returns the files written.  An existing file is an error unless
    ``overwrite``; an unknown name is a ``UsageError``."""
    root = scenarios_root()
    if name == "all":
        sources = sorted(root.glob("*.toml")) + sorted((root / SWEEPS).glob("*.toml"))
    else:
        path = find_shipped_scenario(name, sweeps=True)
        if path is None:
            import difflib

            names = [s.name for s in shipped_scenarios() + shipped_sweeps()]
            close = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise UsageError(f"no shipped scenario named {name!r}{hint} ('crm-cosim "
                             "scenarios' lists them)")
        sources = [path]
    folder = Path(folder)
    targets = [folder / source.relative_to(root) for source in sources]
    existing = [target for target in targets if target.exists()]
    if existing and not overwrite:
        raise UsageError(f"{existing[0]}: exists already (--force overwrites)")
    for source, target in zip(sources, targets, strict=True):
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
        except OSError as error:
            raise UsageError(f"-o {folder}: cannot write {target.name}: "
                             f"{error.strerror or error}") from None
    return targets
