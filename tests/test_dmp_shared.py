"""Shared roll-outs (DMP.rollout(shared=True)), the certificate's: the superposition of
sensitivities kept on disk in units of tau (cdmp._cache.mapped), read back exactly, read-only,
shared by every tau, the motion of the RK4 recurrence to rounding, and never trusted when their
file was altered, so that a damaged cache cannot change what a certificate proves."""

import numpy as np
import pytest
from conftest import min_jerk_demo

from cdmp import DMP, SafeSet, Sphere, certify
from cdmp import dmp as dmp_module
from cdmp._cache import mapped


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CDMP_CACHE", str(tmp_path / "cache"))
    new_process(monkeypatch)
    return tmp_path / "cache"


def new_process(monkeypatch):
    """What a new process keeps in memory: nothing."""
    monkeypatch.setattr(dmp_module, "_FEATURES", dmp_module.RecentCache(8))
    monkeypatch.setattr(dmp_module, "_UNIT", dmp_module.RecentCache(8))


def counting(value):
    calls = []
    return (lambda: calls.append(1) or value.copy()), calls


def alter(path, row, column, value):
    """Write ``value`` into the stored array at ``row, column``, the file still a valid .npy."""
    stored = np.load(path)
    stored[row, column] = value
    np.save(path, stored)


def test_a_mapped_array_is_computed_once_and_read_back_exactly_and_read_only(cache):
    value = np.random.default_rng(0).normal(size=(6, 4))
    compute, calls = counting(value)
    first, again = mapped(b"key", compute, (6, 4)), mapped(b"key", compute, (6, 4))
    assert calls == [1] and np.array_equal(first, value) and np.array_equal(again, value)
    assert not first.flags.writeable and not again.flags.writeable and again.flags.c_contiguous
    assert [p.suffix for p in cache.iterdir()] == [".npy"]


@pytest.mark.parametrize("row, column", [(0, 0), (3, 2), (-1, 0), (-1, 3)])
def test_a_mapped_array_whose_file_was_altered_is_computed_again(cache, row, column):
    value = np.random.default_rng(1).normal(size=(6, 4))
    mapped(b"key", lambda: value, (6, 4))
    (path,) = cache.iterdir()
    alter(path, row, column, np.nextafter(np.load(path)[row, column], np.inf))  # one bit, anywhere
    compute, calls = counting(value)
    assert np.array_equal(mapped(b"key", compute, (6, 4)), value) and calls == [1]


def test_a_mapped_array_of_another_shape_is_computed_again(cache):
    mapped(b"key", lambda: np.zeros((4, 6)), (4, 6))
    compute, calls = counting(np.ones((6, 4)))
    assert np.array_equal(mapped(b"key", compute, (6, 4)), np.ones((6, 4))) and calls == [1]


def test_a_mapped_array_whose_file_is_not_an_array_is_computed_again(cache):
    mapped(b"key", lambda: np.zeros((2, 2)), (2, 2))
    (path,) = cache.iterdir()
    path.write_bytes(b"not an array")
    compute, calls = counting(np.ones((2, 2)))
    assert np.array_equal(mapped(b"key", compute, (2, 2)), np.ones((2, 2))) and calls == [1]


def test_without_a_cache_a_mapped_array_is_computed_each_time(tmp_path, monkeypatch):
    monkeypatch.setenv("CDMP_CACHE", "")
    monkeypatch.chdir(tmp_path)
    compute, calls = counting(np.zeros((2, 3)))
    mapped(b"key", compute, (2, 3)), mapped(b"key", compute, (2, 3))
    assert calls == [1, 1] and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("samples_per_tau", [1000, 2000])
def test_a_shared_rollout_is_the_recurrence_s_motion_to_rounding_and_every_tau_shares_its_entry(
    cache, dmp_3d, samples_per_tau
):
    for tau in (0.7, 1.0, 2.9):
        dmp = dmp_3d.with_task(tau=tau)
        ordinary = dmp.rollout(3 * tau, samples_per_tau)
        shared = dmp.rollout(3 * tau, samples_per_tau, shared=True)
        assert np.array_equal(ordinary[0], shared[0])
        for a, b in zip(ordinary[1:], shared[1:]):
            assert np.abs(a - b).max() <= 1e-12 * np.abs(a).max()
    assert len(list(cache.iterdir())) == 1


def test_a_shared_rollout_from_a_moving_start_is_the_recurrence_s_motion_to_rounding(cache, dmp_3d):
    yd0 = np.array([0.3, -0.2, 0.1])
    ordinary = dmp_3d.rollout(4 * dmp_3d.tau, 500, yd0=yd0, acceleration=False)
    shared = dmp_3d.rollout(4 * dmp_3d.tau, 500, yd0=yd0, acceleration=False, shared=True)
    assert shared[3] is None
    for a, b in zip(ordinary[1:3], shared[1:3]):
        assert np.abs(a - b).max() <= 1e-12 * np.abs(a).max()


def test_a_shared_rollout_reads_back_the_same_motion_to_the_bit(cache, dmp_3d, monkeypatch):
    first = dmp_3d.rollout(samples_per_tau=2000, shared=True)
    new_process(monkeypatch)
    again = dmp_3d.rollout(samples_per_tau=2000, shared=True)
    for a, b in zip(first, again):
        assert np.array_equal(a, b)


def test_without_a_cache_a_shared_rollout_is_the_recurrence_s_to_the_bit(tmp_path, dmp_3d, monkeypatch):
    monkeypatch.setenv("CDMP_CACHE", "")
    monkeypatch.chdir(tmp_path)
    new_process(monkeypatch)
    for a, b in zip(dmp_3d.rollout(samples_per_tau=2000), dmp_3d.rollout(samples_per_tau=2000, shared=True)):
        assert np.array_equal(a, b)
    assert len(dmp_module._UNIT) == 0 and list(tmp_path.iterdir()) == []


def test_a_shared_rollout_needs_a_whole_number_of_steps_per_tau(cache, dmp_3d):
    with pytest.raises(ValueError, match="whole number of steps"):
        dmp_3d.rollout(3.0005 * dmp_3d.tau, 1000, shared=True)


def test_a_certificate_is_not_changed_by_an_altered_sensitivities_file(cache, monkeypatch):
    """A sphere just off the path: sensitivities damaged on disk (every weight's influence on the
    position over a stretch doubled) would move the motion, and the verdict with it."""
    dmp = DMP().fit(*min_jerk_demo([0.0, 0.0], [1.0, 0.0], duration=1.0, n=201, lift=0.3))
    safe_set = SafeSet(avoid=[Sphere([0.5, 0.42], 0.1)])
    want = certify(dmp, safe_set).to_dict()
    for path in cache.iterdir():  # both grids'
        stored = np.load(path)
        stored[2 : 2 + dmp.n_basis, 1000:1500] *= 2.0  # the position's responses to the weights
        np.save(path, stored)
    new_process(monkeypatch)
    assert certify(dmp, safe_set).to_dict() == want


@pytest.mark.parametrize(
    "swap", [((1, 0), (1, 3)), ((0, 2), (4, 2)), ((0, 1), (5, 3))], ids=["in a row", "in a column", "across"]
)
def test_a_mapped_array_whose_file_has_two_words_swapped_is_computed_again(cache, swap):
    value = np.random.default_rng(2).normal(size=(6, 4))
    mapped(b"key", lambda: value, (6, 4))
    (path,) = cache.iterdir()
    stored = np.load(path)
    (a, b) = swap
    stored[a], stored[b] = stored[b], stored[a]  # every word still there: the plain sum checks
    np.save(path, stored)
    compute, calls = counting(value)
    assert np.array_equal(mapped(b"key", compute, (6, 4)), value) and calls == [1]
