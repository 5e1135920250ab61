"""The caches: in memory, values made once and the least recently used dropped first; on disk,
what one process computes the next reads back unchanged, a broken or unwritable cache is passed
by, an empty CDMP_CACHE turns it off."""

import os
import shutil
import subprocess
import time

import casadi as ca
import numpy as np
import pytest

import cdmp._cache as disk
from cdmp import DMP
from cdmp._cache import RecentCache, cached, cached_functions
from cdmp.dmp import Responses


def test_a_kept_value_is_made_once_and_the_least_recently_used_goes_first():
    made = []
    cache = RecentCache(2)

    def make(key):
        return lambda: made.append(key) or key * 10

    assert cache.get(1, make(1)) == 10 and cache.get(2, make(2)) == 20
    assert cache.get(1, make(1)) == 10  # kept, and now the most recently used
    cache.get(3, make(3))  # full: 2 goes
    assert 1 in cache and 3 in cache and 2 not in cache and len(cache) == 2
    assert made == [1, 2, 3]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CDMP_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def counting(value):
    calls = []

    def compute():
        calls.append(1)
        return value

    return compute, calls


def test_a_cached_array_is_computed_once_and_read_back_exactly(cache):
    value = np.random.default_rng(0).normal(size=(5, 7))
    compute, calls = counting(value)
    first, again = cached(b"key", compute), cached(b"key", compute)
    assert len(calls) == 1 and np.array_equal(first, value) and np.array_equal(again, value)
    assert [p.suffix for p in cache.iterdir()] == [".npy"]  # no temporary file left behind


def test_different_keys_do_not_share_an_entry(cache):
    assert cached(b"a", lambda: np.zeros(2))[0] == 0 and cached(b"b", lambda: np.ones(2))[0] == 1


def test_a_corrupt_cache_file_is_recomputed(cache):
    cached(b"key", lambda: np.zeros(3))
    (path,) = cache.iterdir()
    path.write_bytes(b"not an array")
    compute, calls = counting(np.ones(3))
    assert np.array_equal(cached(b"key", compute), np.ones(3)) and len(calls) == 1


def test_the_folder_is_kept_under_its_size_by_dropping_the_least_recently_used(cache, monkeypatch):
    block = np.zeros(1000)  # 8 kB and a header each
    monkeypatch.setattr(disk, "MAX_BYTES", 3 * block.nbytes + 1000)

    def use(key):
        time.sleep(0.02)  # file times advance by the kernel's tick
        compute, calls = counting(block)
        cached(key, compute)
        return bool(calls)

    assert use(b"a") and use(b"b")
    assert not use(b"a")  # read back, and now more recently used than b
    assert use(b"c") and use(b"d")  # four entries do not fit: b, used longest ago, goes
    kept = {key for key in (b"a", b"b", b"c", b"d") if disk._path(key, ("dmp.py",)).exists()}
    assert kept == {b"a", b"c", b"d"}


def test_an_unwritable_cache_folder_is_passed_by(tmp_path, monkeypatch):
    (tmp_path / "file").write_text("a file where the folder should be")
    monkeypatch.setenv("CDMP_CACHE", str(tmp_path / "file" / "cache"))
    assert np.array_equal(cached(b"key", lambda: np.arange(3.0)), np.arange(3.0))


def test_an_empty_cdmp_cache_turns_the_cache_off(tmp_path, monkeypatch):
    monkeypatch.setenv("CDMP_CACHE", "")
    monkeypatch.chdir(tmp_path)
    compute, calls = counting(np.zeros(1))
    cached(b"key", compute), cached(b"key", compute)
    assert len(calls) == 2 and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", [None, "", "some/folder"])
def test_the_cache_is_enabled_exactly_when_it_has_a_folder(value, monkeypatch):
    if value is None:
        monkeypatch.delenv("CDMP_CACHE", raising=False)
    else:
        monkeypatch.setenv("CDMP_CACHE", value)
    assert disk.enabled() == (disk.folder() is not None) == (value != "")


def test_responses_survive_the_round_trip_through_one_array(dmp_3d):
    R = dmp_3d.responses()
    back = Responses.from_stacked(R.stacked())
    for name in ("t", "P", "dP", "ddP", "Phi", "dPhi", "ddPhi"):
        assert np.array_equal(getattr(back, name), getattr(R, name)), name
    assert back.Phi.shape == (len(R.t), DMP().n_basis)


def test_sensitivities_of_every_duration_share_one_cache_entry_rescaled_from_tau_1(cache, dmp_3d):
    from cdmp.solvers.exact._exchange import responses

    for tau in (0.7, 2.5):
        dmp = dmp_3d.with_task(tau=tau)
        got, want = responses(dmp, 3 * tau, 500), dmp.responses(3 * tau, 500)
        for name in ("t", "P", "dP", "ddP", "Phi", "dPhi", "ddPhi"):
            a, b = getattr(got, name), getattr(want, name)
            assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max(), name
    assert len(list(cache.iterdir())) == 1


def squares_and_sines():
    x = ca.SX.sym("x", 2)
    return [ca.Function("square", [x], [x * x]), ca.Function("sine", [x], [ca.sin(x)])]


def test_cached_casadi_functions_are_made_once_and_read_back_computing_the_same(cache):
    made = []

    def make():
        made.append(1)
        return squares_and_sines()

    first = cached_functions(b"key", make, ("shapes.py",))
    again = cached_functions(b"key", make, ("shapes.py",))
    assert len(made) == 1 and [f.name() for f in again] == ["square", "sine"]
    x = np.array([0.3, -1.7])
    for f, g in zip(first, again):
        assert np.array_equal(np.asarray(f(x)), np.asarray(g(x)))


def test_functions_made_by_other_code_are_not_read_back(cache):
    cached_functions(b"key", squares_and_sines, ("shapes.py",))
    made = []
    cached_functions(b"key", lambda: made.append(1) or squares_and_sines(), ("safe_set.py",))
    assert made == [1]


def test_a_corrupt_functions_file_is_made_again(cache):
    cached_functions(b"key", squares_and_sines, ("shapes.py",))
    (path,) = cache.iterdir()
    np.save(path, np.frombuffer(b"not a casadi function", dtype=np.uint8))
    made = []
    functions = cached_functions(b"key", lambda: made.append(1) or squares_and_sines(), ("shapes.py",))
    assert made == [1] and float(functions[0](3.0)[0]) == 9.0


# ------------------------------------------------------------------ compiled functions
needs_compiler = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
DERIVE = "cdmp.solvers.exact._oracle:differentiated"
NAMES = ("wave_0", "wave_1", "wave_2")


def wave():
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p")
    return ca.Function("wave", [x, p], [ca.vertcat(ca.sin(p * x[0]) * x[1], ca.sqrt(1 + x[0] ** 2))])


def compile_wave(key=b"key", code=("shapes.py",)):
    disk.compile_later(key, wave().serialize(), DERIVE, code)


@pytest.fixture
def compiling(cache, monkeypatch):
    """A compiler allowed (the test session turns it off), nothing loaded or compiling yet."""
    monkeypatch.setenv("CDMP_COMPILE", "1")
    monkeypatch.setattr(disk, "_LOADED", {})
    monkeypatch.setattr(disk, "_COMPILING", {})
    return cache


@needs_compiler
def test_compiled_functions_compute_exactly_what_casadi_evaluates_and_leave_only_their_library(compiling):
    from cdmp.solvers.exact._oracle import differentiated

    assert disk.compiled(b"key", NAMES, ("shapes.py",)) is None  # nothing compiled yet
    compile_wave()
    assert disk.finish_compiling(timeout=120)
    fast = disk.compiled(b"key", NAMES, ("shapes.py",))
    assert fast is not None and fast is disk.compiled(b"key", NAMES, ("shapes.py",))  # loaded once
    rng = np.random.default_rng(0)
    for f, g in zip(differentiated(wave()), fast):
        args = [rng.normal(size=f.size_in(i)) * 3 for i in range(f.n_in())]
        for a, b in zip(f.call(args), g.call(args)):
            assert np.array_equal(np.asarray(a), np.asarray(b))
    assert [p.suffix for p in compiling.iterdir()] == [".so"]  # no source or partial file left
    assert disk.compiled(b"key", NAMES, ("safe_set.py",)) is None  # other modules: not theirs


def test_with_compiling_turned_off_nothing_is_compiled_or_loaded(compiling, monkeypatch):
    monkeypatch.setenv("CDMP_COMPILE", "0")
    compile_wave()
    assert not disk._COMPILING and disk.compiled(b"key", NAMES, ("shapes.py",)) is None


@needs_compiler
def test_a_compiler_that_fails_leaves_only_its_mark_and_is_not_tried_again(compiling, monkeypatch):
    monkeypatch.setenv("CC", "false")  # exits 1 without writing anything
    compile_wave()
    assert disk._COMPILING and not disk.finish_compiling(timeout=120)
    assert [p.suffix for p in compiling.iterdir()] == [".failed"]
    assert disk.compiled(b"key", NAMES, ("shapes.py",)) is None
    monkeypatch.setattr(disk, "_COMPILING", {})  # a later process
    compile_wave()
    assert not disk._COMPILING


@needs_compiler
def test_a_library_that_does_not_load_is_removed(compiling):
    path = disk._library(b"key", ("shapes.py",))
    path.parent.mkdir(parents=True)
    path.write_bytes(b"not a shared library")
    assert disk.compiled(b"key", NAMES, ("shapes.py",)) is None and not path.exists()


@needs_compiler
def test_one_compiler_runs_at_a_time(compiling):
    compile_wave(b"one")
    compile_wave(b"two")
    assert len(disk._COMPILING) == 1 and disk.finish_compiling(timeout=120)
    compile_wave(b"two")  # the first is done
    assert disk.finish_compiling(timeout=120) and disk.compiled(b"two", NAMES, ("shapes.py",)) is not None


@needs_compiler
def test_nothing_is_compiled_while_another_process_compiles_unless_its_lock_is_stale(compiling):
    path = disk._library(b"key", ("shapes.py",))
    path.parent.mkdir(parents=True)
    lock = path.parent / disk.COMPILER_LOCK
    lock.touch()  # another process's compiler at work
    compile_wave()
    assert not disk._COMPILING
    old = time.time() - disk.STALE_LOCK - 1
    os.utime(lock, (old, old))  # a compiler that died long ago
    compile_wave()
    assert disk._COMPILING and disk.finish_compiling(timeout=120)
    assert disk.compiled(b"key", NAMES, ("shapes.py",)) is not None and not lock.exists()


@needs_compiler
def test_a_lock_names_its_compiler_and_one_whose_compiler_is_gone_is_taken_over(compiling, monkeypatch):
    compile_wave()
    (path,) = disk._COMPILING
    lock = path.parent / disk.COMPILER_LOCK
    assert lock.read_text() == str(disk._COMPILING[path].pid)
    assert disk.finish_compiling(timeout=120) and not lock.exists()
    gone = subprocess.Popen(["true"])
    gone.wait()
    lock.write_text(str(gone.pid))  # a compiler killed with its job: its lock left behind
    monkeypatch.setattr(disk, "_COMPILING", {})
    compile_wave(b"other")
    assert disk._COMPILING and disk.finish_compiling(timeout=120)
    assert disk.compiled(b"other", NAMES, ("shapes.py",)) is not None and not lock.exists()


def test_planned_before_says_whether_an_earlier_plan_asked_and_needs_a_compiler(compiling, monkeypatch):
    assert not disk.planned_before(b"key", ("shapes.py",))
    assert disk.planned_before(b"key", ("shapes.py",))
    assert not disk.planned_before(b"key", ("safe_set.py",))  # other modules: another mark
    monkeypatch.setenv("CDMP_COMPILE", "0")
    assert not disk.planned_before(b"other", ("shapes.py",)) and not disk.planned_before(
        b"other", ("shapes.py",)
    )
