"""Configuration: defaults, dotted overrides, error messages naming the field, YAML round trip."""

from __future__ import annotations

from pathlib import Path

import pytest

from slam2d.config import SlamConfig, build_config, dump_config, load_config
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
