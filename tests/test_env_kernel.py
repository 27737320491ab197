"""The compiled sampler of the bench's environments (softarm_fmu.evaluation.env_kernel).

Every scene must be the Python sampler's, byte for byte (every number of its description, its
kinds, its duration), for every distribution and for specs that exercise the rules differently
(one kind, more obstacles and walls, spheres only); the generator must be left where the Python
sampler leaves it; a spec the kernel does not apply to, and a machine without a compiler, draw
in Python.  ``tests/test_environment_values.py`` compares the scenes (now drawn by the kernel)
with a file recorded before the kernel existed.
"""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from softarm_fmu.errors import ParameterError, SoftArmError
from softarm_fmu.evaluation import env_kernel
from softarm_fmu.evaluation import environments as E


@pytest.fixture(scope="module", autouse=True)
def _kernel_loaded() -> None:
    if env_kernel.library() is None:  # the CI machine has a compiler and numpy's library: a failure, not a skip
        pytest.fail(f"the environment kernel did not load: {env_kernel.status()}")


def _scene(env: E.Environment) -> str:
    sc = env.scenario
    return json.dumps([E.environment_dict(sc), sc.description, list(env.kinds), env.distribution], sort_keys=True)


@pytest.mark.parametrize("dist", ["paper", "clutter", "body", "mixed"])
def test_the_compiled_scenes_are_the_python_ones(dist: str) -> None:
    for seed in range(400):
        assert _scene(E.generate(seed, dist)) == _scene(E.generate(seed, dist, compiled=False)), (dist, seed)


SPECS = {
    "paper, spheres only": E.PaperSpec(name="p1", kinds=("sphere",)),
    "paper, 2-5 obstacles, 2 walls, tight": E.PaperSpec(name="p2", n_obstacles=(2, 5), max_walls=2, min_gap=0.02),
    "body, walls and fences": E.BodySpec(name="b1", kinds=("wall", "fence", "curtain", "floor_box"), max_fences=2),
    "mixed, 4-6 obstacles": E.BodySpec(name="m1", kinds=E.ALL_KINDS, n_obstacles=(4, 6)),
    "clutter, mostly spheres": E.ClutterSpec(name="c1", p_sphere=0.9, n_obstacles=(2, 4)),
}


@pytest.mark.parametrize("name", list(SPECS))
def test_the_compiled_scenes_are_the_python_ones_for_other_specs(name: str) -> None:
    spec = SPECS[name]
    for seed in range(60):
        assert _scene(E.generate(seed, spec)) == _scene(E.generate(seed, spec, compiled=False)), (name, seed)


@pytest.mark.parametrize("dist", ["paper", "body", "clutter"])
def test_the_generator_is_left_where_python_leaves_it(dist: str) -> None:
    sp = E.resolve_spec(dist)
    body0 = E._default_start_body()
    for seed in range(20):
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        got = E._draw_compiled(a, sp, body0[-1], body0, 0.015)
        want = E._draw_python(b, sp, body0[-1], body0, 0.015)
        assert np.array_equal(got[0], want[0]) and got[2] == want[2]
        assert a.random() == b.random() and a.normal() == b.normal() and a.integers(7) == b.integers(7)


def test_a_kind_the_family_does_not_draw_is_left_to_python() -> None:
    bad = E.PaperSpec(name="bad", kinds=("wall", "fence"))
    body0 = E._default_start_body()
    assert env_kernel.sample(np.random.default_rng(0), bad, "paper", bad.kinds, body0[-1], body0, 0.015,
                             all_kinds=E.ALL_KINDS, family_kinds=E.PaperSpec().kinds, goal_margin=E.GOAL_MARGIN,
                             sensor_range=E.SENSOR_RANGE, gap_slack=E.GAP_SLACK, max_tries=10,
                             obstacle_tries=10) is None
    with pytest.raises(ParameterError, match="obstacle kind 'fence'"):
        for seed in range(20):  # the Python sampler names it when it draws it
            E.generate(seed, bad)


def test_no_valid_environment_is_the_same_error() -> None:
    crowded = E.PaperSpec(name="full", n_obstacles=(1, 1), goal_distance=(0.12, 0.12), min_gap=5.0,
                          sphere_radius=(0.4, 0.5), kinds=("sphere",))
    with pytest.raises(SoftArmError, match=r"no valid environment for seed 3 \(full distribution\) in 1000 attempts"):
        E.generate(3, crowded)


def test_without_a_compiler_python_draws_and_says_why(no_compiler) -> None:
    assert env_kernel.library() is None and "no C compiler found" in env_kernel.status()
    assert _scene(E.generate(5, "mixed")) == _scene(E.generate(5, "mixed", compiled=False))


def test_the_spec_is_packed_as_the_kernel_reads_it() -> None:
    """Every number of every spec class lands in the kernel's struct: the count matches, and each
    field (but the name, the kinds and the per-family gaps) changes the packed numbers."""
    env_kernel.library()
    for spec in (E.PaperSpec(), E.BodySpec(), E.ClutterSpec()):
        base = env_kernel._spec_numbers(spec, 0.015, 0.01, 0.04, 1e-9)
        assert len(base) == env_kernel._status["spec_doubles"]
        for f in dataclasses.fields(spec):
            if f.name in ("name", "kinds"):
                continue
            v = getattr(spec, f.name)
            bumped = (tuple((a + 1, b + 1) for a, b in v) if f.name == "float_plate" else
                      tuple(x + 1 for x in v) if isinstance(v, tuple) else v + 1)
            assert env_kernel._spec_numbers(dataclasses.replace(spec, **{f.name: bumped}), 0.015, 0.01, 0.04,
                                            1e-9) != base, (type(spec).__name__, f.name)


def test_without_numpys_random_library_python_draws_and_says_why(monkeypatch, tmp_path) -> None:
    monkeypatch.setattr(env_kernel, "_numpy_random", lambda: (tmp_path, tmp_path / "libnpyrandom.a"))
    env_kernel.library.cache_clear()
    try:
        assert env_kernel.library() is None
        assert "numpy's C random library is not installed here" in env_kernel.status()
        assert str(tmp_path / "libnpyrandom.a") in env_kernel.status()
        assert _scene(E.generate(9, "paper")) == _scene(E.generate(9, "paper", compiled=False))
    finally:
        env_kernel.library.cache_clear()


def test_a_library_that_draws_otherwise_is_not_used(monkeypatch) -> None:
    """The load-time probe compares the kernel's draws with the Generator's: when they differ (here
    the Generator numpy draws from is one step ahead), the kernel is not used and Python draws."""
    def ahead() -> tuple:
        a, b = np.random.default_rng(1), np.random.default_rng(1)
        b.random()
        return a, b

    env_kernel.library.cache_clear()
    monkeypatch.setattr(env_kernel, "_probe_generators", ahead)
    try:
        assert env_kernel.library() is None
        assert "does not draw as numpy.random.Generator" in env_kernel.status()
        assert _scene(E.generate(2, "body")) == _scene(E.generate(2, "body", compiled=False))
    finally:
        monkeypatch.undo()
        env_kernel.library.cache_clear()
    assert env_kernel.library() is not None
