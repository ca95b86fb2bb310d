"""The estimator registry: every configurable estimator is registered, builds, and keeps the protocol."""

from __future__ import annotations

import typing

from slam2d.config import SlamConfig, build_config
from slam2d.estimator import Estimator
from slam2d.estimators import REGISTRY, TsdfMapping, make_estimator


def test_registry_names_are_the_config_choices() -> None:
    choices = typing.get_args(SlamConfig.model_fields["estimator"].annotation)
    assert set(choices) == set(REGISTRY)
    assert SlamConfig().estimator in REGISTRY


def test_every_registered_estimator_builds_and_has_the_protocol() -> None:
    for name, info in REGISTRY.items():
        est = make_estimator(build_config(None, [f"estimator={name}"]))
        assert type(est) is info.load()
        for method in ("update", "snapshot", "result"):
            assert callable(getattr(est, method)), (name, method)
        _: Estimator = est


def test_tsdf_maps_wrap_only_estimators_without_their_own() -> None:
    for name, info in REGISTRY.items():
        est = make_estimator(build_config(None, [f"estimator={name}", "maps.map_type=tsdf"]))
        assert isinstance(est, TsdfMapping) != info.own_tsdf, name
