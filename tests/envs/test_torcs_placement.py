"""Placement of TORCS and its controller (envs/torcs/placement.py, docs/torcs.md)."""

from __future__ import annotations

import os

import pytest

from mixgail.envs.torcs import placement
from mixgail.envs.torcs.install import unavailable_reason
from mixgail.errors import MixgailError


needs_torcs = pytest.mark.skipif((reason := unavailable_reason()) is not None, reason=f"TORCS unavailable: {reason}")


def test_cpus_the_process_may_not_use_are_refused():
    with pytest.raises(MixgailError, match="CPU\\(s\\) 9999 that this process may not use") as info:
        placement.check_cpus([placement.allowed_cpus()[0], 9999], "cpus")
    assert "\n" not in str(info.value)
    with pytest.raises(MixgailError, match="may not use"):
        placement.place_single_env(9999, placement=True)


def test_no_placement_leaves_the_controller_alone():
    before = os.sched_getaffinity(0)
    assert placement.place_single_env(None, placement=False) == (None, None)
    assert os.sched_getaffinity(0) == before


def test_a_user_affinity_is_respected(monkeypatch):
    monkeypatch.setattr(placement, "user_set_affinity", lambda: True)
    before = os.sched_getaffinity(0)
    assert placement.place_single_env(None, placement=True) == (None, None)
    assert os.sched_getaffinity(0) == before


def test_controller_pin_is_restored(monkeypatch):
    monkeypatch.setattr(placement, "user_set_affinity", lambda: False)
    before = os.sched_getaffinity(0)
    cpu, pin = placement.place_single_env(None, placement=True)
    try:
        assert cpu in before and os.sched_getaffinity(0) == {cpu}
    finally:
        pin.release()
    assert os.sched_getaffinity(0) == before


@needs_torcs
def test_single_env_puts_torcs_on_the_controllers_cpu(monkeypatch):
    from mixgail.envs.torcs.env import TorcsEnv

    monkeypatch.setattr(placement, "user_set_affinity", lambda: False)  # as on an unrestricted machine
    before = os.sched_getaffinity(0)
    env = TorcsEnv()
    try:
        env.reset(seed=0)
        child = env.worker.process.proc.pid
        assert os.sched_getaffinity(child) == {env.cpu} == os.sched_getaffinity(0)
    finally:
        env.close()
    assert os.sched_getaffinity(0) == before


@needs_torcs
def test_placement_off_leaves_the_inherited_affinity():
    from mixgail.envs.torcs.env import TorcsEnv

    before = os.sched_getaffinity(0)
    env = TorcsEnv(placement=False)
    try:
        env.reset(seed=0)
        assert env.cpu is None and os.sched_getaffinity(env.worker.process.proc.pid) == before
        assert os.sched_getaffinity(0) == before
    finally:
        env.close()


@needs_torcs
def test_vector_env_places_round_robin_and_validates_cpus():
    from mixgail.envs.torcs.vector import TorcsVectorEnv

    cpus = placement.allowed_cpus()
    env = TorcsVectorEnv(3, cpus=cpus)
    try:
        env.reset(seed=0)
        for i, worker in enumerate(env.workers):
            assert os.sched_getaffinity(worker.process.proc.pid) == {cpus[i % len(cpus)]}
    finally:
        env.close()
    with pytest.raises(MixgailError, match="may not use"):
        TorcsVectorEnv(2, cpus=[9999])
