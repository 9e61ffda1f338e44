"""Every kernel parameter of SimulationParams reaches the kernel's ParamsC, under its own name.

A parameter added on one side only fails here: a SimulationParams field declared for the
kernel without its ParamsC field, a ParamsC field without its key, or a field left out of
the kernel unawares.
"""

import dataclasses
import math

import pytest
from sim_scenes import plane

from simulator import Releases, SimulationParams
from simulator.core import _engine
from simulator.params import DERIVED_KERNEL_PARAMS

# SimulationParams fields that the kernel does not take under their own name: the materials
# go as MaterialC, the tracking mode and the bundle ratio feed derived ParamsC fields.
NOT_KERNEL = {"materials", "default_material", "tracking", "bundle_ratio"}

# A valid value, other than the default, of every kernel field (a new one needs its own).
OTHER = dict(dt=0.02, stop_speed=0.4, max_impacts=1234, max_time=123.0, contact_tolerance=0.02,
             min_fragment_volume=2e-4, density=2500.0, gravity=9.5, adaptive=False,
             max_step=0.25, settle_height=0.03, settle_hops=7, track_volume=2e-3,
             fragment_budget=1000, particle_budget=256, dust_budget=16, raster_volume=0.1,
             harm_split=3, block_sigma=0.35, rest_stop=True)

VOLUMES = (1.0, 2.0)             # m3, one release: 3 m3


def _kernel_fields():
    return {f.name: f for f in dataclasses.fields(SimulationParams)
            if f.metadata.get("kernel") is not None}


def _engine_for(p, fragmentation=False):
    return _engine(plane(30.0, nx=30, ny=10), Releases([[5.0, 5.0]], volumes=VOLUMES), p, [],
                   [], fragmentation=fragmentation, seed=1, keep_upto=0)


def test_every_field_is_a_kernel_field_or_named_as_not_one():
    names = {f.name for f in dataclasses.fields(SimulationParams)}
    assert set(_kernel_fields()) == names - NOT_KERNEL
    assert set(OTHER) == set(_kernel_fields())
    assert not set(DERIVED_KERNEL_PARAMS) & names


def test_the_kernel_holds_every_parameter_under_its_own_name():
    p = SimulationParams(**OTHER, tracking="full", bundle_ratio=2.0)
    held = _engine_for(p, fragmentation=True).params()
    assert held == p.kernel_dict(True, release_volume=sum(VOLUMES))
    assert set(held) == set(_kernel_fields()) | set(DERIVED_KERNEL_PARAMS)
    defaults = SimulationParams()
    for name, f in _kernel_fields().items():
        as_kernel = f.metadata["kernel"]
        assert held[name] == as_kernel(OTHER[name]), name
        assert held[name] != as_kernel(getattr(defaults, name)), name
    assert held["fragmentation"] == 1 and held["bounded"] == 0
    assert held["inv_log_ratio"] == 1.0 / math.log(2.0)
    assert held["quantum"] == 3.0 / 256 and held["dust_quantum"] == 3.0 / 16


def test_the_defaults_reach_the_kernel():
    p = SimulationParams()
    held = _engine_for(p).params()
    assert held == p.kernel_dict(False, release_volume=sum(VOLUMES))
    assert held["bounded"] == 1 and held["fragmentation"] == 0


def test_the_engine_refuses_a_key_that_is_no_kernel_field(monkeypatch):
    p = SimulationParams()
    d = p.kernel_dict(False, release_volume=3.0)
    monkeypatch.setattr(SimulationParams, "kernel_dict",
                        lambda self, fragmentation, release_volume: dict(d, new_thing=1.0))
    with pytest.raises(ValueError, match="new_thing"):
        _engine_for(p)


def test_the_engine_refuses_a_missing_kernel_field(monkeypatch):
    p = SimulationParams()
    d = p.kernel_dict(False, release_volume=3.0)
    del d["settle_hops"]
    monkeypatch.setattr(SimulationParams, "kernel_dict",
                        lambda self, fragmentation, release_volume: d)
    with pytest.raises(ValueError, match="settle_hops"):
        _engine_for(p)
