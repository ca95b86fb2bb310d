"""Configuration: defaults, dotted overrides, error messages naming the field, YAML round trip, keys
that moved (one warning line each), and the config package's independence of the rest of slam2d."""

from __future__ import annotations

import ast
import logging
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

import slam2d.config
from slam2d.config import MOVED_KEYS, SENSOR_NAMES, SlamConfig, build_config, dump_config, load_config
from slam2d.errors import ConfigError


def test_defaults_validate() -> None:
    cfg = build_config()
    assert cfg == SlamConfig()
    assert cfg.pf.n_particles == 30
    assert cfg.grid.resolution == pytest.approx(0.05)
    assert cfg.pf.resampler == "stratified"


def test_overrides_apply() -> None:
    cfg = build_config(None, ["pf.n_particles=100", "grid.resolution=0.1"])
    assert cfg.pf.n_particles == 100
    assert isinstance(cfg.pf.n_particles, int)
    assert cfg.grid.resolution == pytest.approx(0.1)
    # untouched fields keep their defaults
    assert cfg.grid.chunk_cells == SlamConfig().grid.chunk_cells
    assert cfg.motion == SlamConfig().motion


def test_overrides_win_over_base() -> None:
    cfg = build_config({"pf": {"n_particles": 7, "resampler": "systematic"}}, ["pf.n_particles=9"])
    assert cfg.pf.n_particles == 9
    assert cfg.pf.resampler == "systematic"


@pytest.mark.parametrize(
    ("override", "field", "fragment"),
    [
        ("pf.n_particles=-3", "pf.n_particles", "greater than or equal"),
        ("pf.foo=1", "pf.foo", "not permitted"),
        ("nosuchsection.x=1", "nosuchsection", "not permitted"),
        ("pf.resampler=bogus", "pf.resampler", "stratified"),
        ("pf.n_particles=abc", "pf.n_particles", "integer"),
        ("grid.resolution=fine", "grid.resolution", "number"),
        ("grid.l_occ=.inf", "grid.l_occ", "must be a finite number"),
        ("motion.alpha1=.inf", "motion.alpha1", "must be a finite number"),
    ],
)
def test_bad_values_name_the_field(override: str, field: str, fragment: str) -> None:
    with pytest.raises(ConfigError) as exc:
        build_config(None, [override])
    assert exc.value.field == field
    assert f"'{field}'" in str(exc.value)
    assert fragment in str(exc.value)


@pytest.mark.parametrize(
    "override",
    [
        "grid.l_occ=.nan",
        "motion.alpha2=.nan",
        "grid.resolution=.inf",
        "grid.resolution=.nan",
        "pf.temperature=.nan",
    ],
)
def test_non_finite_floats_rejected_as_non_finite(override: str) -> None:
    """Every NaN / inf float is reported as 'must be a finite number', whatever the field's bounds."""
    field = override.split("=")[0]
    with pytest.raises(ConfigError) as exc:
        build_config(None, [override])
    assert exc.value.field == field
    assert "must be a finite number" in str(exc.value)


def test_override_without_equals() -> None:
    with pytest.raises(ConfigError) as exc:
        build_config(None, ["pf.n_particles"])
    assert exc.value.field == "pf.n_particles"
    assert "key=value" in str(exc.value)


def test_override_into_a_value_is_rejected() -> None:
    with pytest.raises(ConfigError) as exc:
        build_config(None, ["seed.x=1"])
    assert exc.value.field.startswith("seed")


def test_load_partial_yaml_merges_with_defaults(tmp_path: Path) -> None:
    p = tmp_path / "partial.yaml"
    p.write_text("pf:\n  n_particles: 55\ngrid:\n  l_occ: 1.25\n")
    cfg = load_config(p, ["seed=4"])
    d = SlamConfig()
    assert cfg.pf.n_particles == 55
    assert cfg.grid.l_occ == pytest.approx(1.25)
    assert cfg.seed == 4
    assert cfg.pf.resampler == d.pf.resampler
    assert cfg.grid.resolution == d.grid.resolution
    assert cfg.motion == d.motion and cfg.sim == d.sim and cfg.laser == d.laser


def test_load_empty_file_gives_defaults(tmp_path: Path) -> None:
    p = tmp_path / "empty.yaml"
    p.write_text("")
    assert load_config(p) == SlamConfig()


def test_malformed_yaml_names_file(tmp_path: Path) -> None:
    p = tmp_path / "broken.yaml"
    p.write_text("pf:\n  n_particles: [1, 2\n  resampler: x\n")
    with pytest.raises(ConfigError) as exc:
        load_config(p)
    assert exc.value.field == str(p)
    assert "broken.yaml" in str(exc.value)
    assert "YAML" in str(exc.value)


def test_non_mapping_yaml_and_missing_file(tmp_path: Path) -> None:
    p = tmp_path / "list.yaml"
    p.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError) as exc:
        load_config(p)
    assert exc.value.field == str(p)
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError) as exc2:
        load_config(missing)
    assert exc2.value.field == str(missing)


def test_bad_value_in_file_names_dotted_field(tmp_path: Path) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text("grid:\n  chunk_cells: 3\n")
    with pytest.raises(ConfigError) as exc:
        load_config(p)
    assert exc.value.field == "grid.chunk_cells"


def test_dump_load_roundtrip(tmp_path: Path) -> None:
    cfg = build_config(
        None,
        ["pf.n_particles=123", "grid.resolution=0.07", "laser.max_range=25.5", "pf.resampler=multinomial"],
    )
    p = tmp_path / "full.yaml"
    p.write_text(dump_config(cfg))
    back = load_config(p)
    assert back == cfg
    assert back != SlamConfig()
    # defaults (with a None field) also round-trip
    p.write_text(dump_config(SlamConfig()))
    assert load_config(p) == SlamConfig()


# --- keys that moved ----------------------------------------------------------------------------


def _moved_lines(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == "slam2d.config"]


@pytest.mark.parametrize(("old", "new"), sorted(MOVED_KEYS.items()))
def test_moved_key_override_maps_to_new_key_with_one_warning(
    old: str, new: str, caplog: pytest.LogCaptureFixture
) -> None:
    value = "gmapping" if new == "motion.model" else "0.37"
    with caplog.at_level(logging.WARNING, logger="slam2d.config"):
        cfg = build_config(None, [f"{old}={value}"])
    section, name = new.split(".")
    got = getattr(getattr(cfg, section), name)
    assert got == (value if new == "motion.model" else pytest.approx(0.37))
    assert cfg == build_config(None, [f"{new}={value}"])
    assert _moved_lines(caplog) == [f"warning: config key {old} is deprecated; use {new}"]


def test_moved_keys_in_a_file_warn_once_each(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    p = tmp_path / "old.yaml"
    p.write_text("rbpf:\n  motion_model: gmapping\n  srr: 0.3\n  n_particles: 12\n")
    with caplog.at_level(logging.WARNING, logger="slam2d.config"):
        cfg = load_config(p, ["rbpf.srr=0.4"])
    assert cfg.motion.model == "gmapping"
    assert cfg.motion.srr == pytest.approx(0.4)  # the override wins over the file
    assert cfg.rbpf.n_particles == 12
    assert _moved_lines(caplog) == [
        "warning: config key rbpf.srr is deprecated; use motion.srr",
        "warning: config key rbpf.motion_model is deprecated; use motion.model",
    ]


def test_new_key_wins_over_old_key_and_current_keys_do_not_warn(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.WARNING, logger="slam2d.config"):
        assert build_config({"rbpf": {"stt": 0.5}}, ["motion.stt=0.6"]).motion.stt == pytest.approx(0.6)
        assert build_config({"rbpf": {"stt": 0.5}, "motion": {"stt": 0.7}}).motion.stt == pytest.approx(0.7)
        assert build_config(None, ["motion.stt=0.8", "rbpf.stt=0.9"]).motion.stt == pytest.approx(0.9)
    assert len(_moved_lines(caplog)) == 3
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="slam2d.config"):
        build_config(None, ["motion.srr=0.2", "rbpf.n_particles=5"])
        dump_config(SlamConfig())
    assert _moved_lines(caplog) == []


def test_moved_keys_are_gone_from_the_old_section() -> None:
    dumped = yaml.safe_load(dump_config(SlamConfig()))
    for old, new in MOVED_KEYS.items():
        old_section, old_name = old.split(".")
        new_section, new_name = new.split(".")
        assert old_name not in dumped[old_section]
        assert new_name in dumped[new_section]


def test_moved_key_prints_one_line_on_stderr() -> None:
    """Without logging set up (the CLI), the warning is one line on stderr."""
    proc = subprocess.run(
        [sys.executable, "-m", "slam2d.cli", "config", "--set", "rbpf.srr=0.25"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert proc.stderr.splitlines() == ["warning: config key rbpf.srr is deprecated; use motion.srr"]
    assert yaml.safe_load(proc.stdout)["motion"]["srr"] == pytest.approx(0.25)


# --- the package's own imports ------------------------------------------------------------------


def _slam2d_imports(path: Path) -> set[str]:
    """Every slam2d module ``path`` imports (at any depth of the file, lazy imports included)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "slam2d")
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}: relative import"
            if node.module is not None and node.module.split(".")[0] == "slam2d":
                found.add(node.module)
    return found


def test_config_package_imports_no_other_slam2d_package() -> None:
    files = sorted(Path(slam2d.config.__file__).parent.glob("*.py"))
    assert len(files) >= 6
    for path in files:
        for module in _slam2d_imports(path):
            assert module == "slam2d.errors" or module.startswith("slam2d.config"), f"{path.name}: {module}"


def test_sensor_names_are_the_catalogue() -> None:
    from slam2d.sensors.specs import all_sensors

    assert tuple(s.name for s in all_sensors()) == SENSOR_NAMES
    with pytest.raises(ConfigError) as exc:
        build_config(None, ["sim.sensor=nosuch"])
    assert exc.value.field == "sim.sensor"
    assert build_config(None, ["sim.sensor=ir_ring5"]).sim.sensor == "ir_ring5"


def test_estimators_read_only_their_own_sections() -> None:
    """No estimator reads another estimator's section (shared sections: grid, laser, motion, maps)."""
    own = {"filters/pf_slam.py": "pf", "filters/rbpf.py": "rbpf", "graph/slam.py": "graph"}
    own["filters/fastslam.py"] = "multiscan"
    root = Path(slam2d.config.__file__).parents[1]
    for rel, section in own.items():
        text = (root / rel).read_text()
        for other in set(own.values()) - {section}:
            assert re.search(rf"\bcfg\.{other}\b", text) is None, f"{rel} reads cfg.{other}"
