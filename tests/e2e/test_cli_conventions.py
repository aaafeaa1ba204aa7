"""The CLI's conventions, over every command: one exit code per kind of mistake, --version,
examples in --help, "did you mean", the output flags' one name, renamed keys all at once
and ``crm-cosim migrate``."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from crm_cosim import __version__
from tests.e2e.conftest import FIXED_POINT, check_one_line, cli, one_error_line

#: every command with a missing input file (2: an input file is wrong)
MISSING_INPUT = {
    "run": ["run", "{missing}.toml"],
    "validate": ["validate", "{missing}.toml"],
    "migrate": ["migrate", "{missing}.toml"],
    "layout": ["layout", "{missing}.toml"],
    "sweep": ["sweep", "{missing}.toml"],
    "replay": ["replay", "{missing}.mcap"],
    "fmu info": ["fmu", "info", "{missing}.fmu"],
}


@pytest.mark.parametrize("command", sorted(MISSING_INPUT))
def test_a_missing_input_file_exits_2_in_every_command(command: str, tmp_path: Path) -> None:
    args = [a.format(missing=tmp_path / "nope") for a in MISSING_INPUT[command]]
    one_error_line(cli(*args), 2, "nope")


@pytest.mark.parametrize("command", ["run", "validate", "migrate", "scenarios", "sweep", "replay",
                                     "layout", "schema", "fmu info", "fmu build"])
def test_an_unknown_option_exits_2_and_help_has_examples(command: str) -> None:
    words = command.split()
    result = cli(*words, "--no-such-option")
    one_error_line(result, 2, "--no-such-option" if command in ("schema", "fmu build")
                   else "")
    shown = cli(*words, "--help")
    assert shown.returncode == 0 and "examples:\n  crm-cosim " in shown.stdout, shown.stdout


def test_version() -> None:
    result = cli("--version")
    assert result.returncode == 0 and result.stdout.strip() == f"crm-cosim {__version__}"


def test_a_mistyped_command_gets_a_suggestion() -> None:
    line = one_error_line(cli("rnu", "x.toml"), 2, "invalid choice: 'rnu'")
    assert line.endswith("did you mean 'run'? (see 'crm-cosim --help')"), line
    one_error_line(cli("fmu", "inof", "x.fmu"), 2, "did you mean 'info'?")


def test_a_mistyped_key_gets_a_suggestion(tmp_path: Path) -> None:
    text = FIXED_POINT.read_text().replace("n_clusters", "n_cluster", 1)
    path = tmp_path / "typo.toml"
    path.write_text(text)
    one_error_line(cli("validate", path), 2, "unknown key 'n_cluster' in model",
                   "did you mean 'n_clusters'?")


def test_an_old_output_flag_still_works_with_a_warning(tmp_path: Path) -> None:
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'base = "{FIXED_POINT}"\n[grid]\n"model.n_clusters" = [4, 5]\n')
    result = cli("sweep", sweep, "--list", "--out", tmp_path / "o", "--timeout", "5")
    assert result.returncode == 0, result.stderr
    warnings = result.stderr.splitlines()
    assert warnings == [
        "crm-cosim: warning: --out is now called --output; the old name goes in the next "
        "release",
        "crm-cosim: warning: --timeout is now called --connect-timeout; the old name goes in "
        "the next release"], warnings
    assert "2 runs" in result.stdout


OLD = '''# an old scenario: four names renamed since
name = "old"
[seeds]
model = 3   # the model's seed

[model]
order = 2          # library degree
coefficients = "inverse_distance"
'''


def test_every_renamed_key_in_one_message_then_migrate(tmp_path: Path) -> None:
    text = FIXED_POINT.read_text()
    base = tomllib.loads(text)
    assert "seeds" not in base or "model" not in base["seeds"]
    path = tmp_path / "old.toml"
    # the shipped scenario with its keys given their old names
    old = (text.replace("poly_order", "order", 1)
           .replace('decomposition = "pinv"', 'coefficients = "inverse_distance"', 1)
           .replace("reach_distance", "tolerance", 1))
    assert old != text
    path.write_text(old)
    line = one_error_line(cli("validate", path, "--set", "seeds.model=3"), 2)
    for part in ("seeds.model: renamed to 'random_state'", "model.order: renamed to "
                 "'poly_order'", "model.coefficients: renamed to 'decomposition'",
                 "model.coefficients: 'inverse_distance' is now called 'idw'",
                 f"`crm-cosim migrate {path}` rewrites them"):
        assert part in line, (part, line)
    migrated = tmp_path / "new.toml"
    result = cli("migrate", path, "-o", migrated)
    assert result.returncode == 0, result.stderr
    assert f"{migrated}: " in result.stdout and "name(s) rewritten" in result.stdout
    assert path.read_text() == old  # --output: the old file is left as it was
    assert cli("validate", migrated).returncode == 0
    data = tomllib.loads(migrated.read_text())
    assert data["model"]["poly_order"] == tomllib.loads(old)["model"]["order"]
    assert data["model"]["decomposition"] == "idw"


def test_migrate_in_place_keeps_comments(tmp_path: Path) -> None:
    path = tmp_path / "old.toml"
    path.write_text(OLD)
    result = cli("migrate", path)
    assert result.returncode == 0, result.stderr
    text = path.read_text()
    assert "random_state = 3   # the model's seed" in text
    assert "poly_order = 2          # library degree" in text
    assert 'decomposition = "idw"' in text and "# an old scenario" in text
    again = cli("migrate", path)
    assert again.returncode == 0 and "nothing to rewrite" in again.stdout
    check_one_line(*_bad_toml(tmp_path), 2, "invalid TOML")


def _bad_toml(tmp_path: Path) -> tuple[int, str, str]:
    path = tmp_path / "bad.toml"
    path.write_text("[model\n")
    result = cli("migrate", path)
    return result.returncode, result.stdout, result.stderr
