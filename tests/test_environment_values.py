"""The random environments are the same scenes, number for number, as when their claims were measured.

The bench's and the claims' figures are statements about the scenes of given seeds, so the
samplers' speed-ups (cheaper draws, cheaper obstacle construction, cheaper rejection tests)
must not move a single number.  ``tests/data/environments.npz`` holds, for the first
:data:`SEEDS` seeds of each distribution, every number a scene is made of (goal, duration,
each obstacle's centre, axes, sizes, radius, and the derived values the distance queries
use), recorded by :func:`record` at the commit stored in the file as ``commit``.
Regenerate (only for a deliberate change of a distribution, saying so) with::

    python tests/test_environment_values.py
"""
from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from softarm_fmu.evaluation import environments
from softarm_fmu.world.obstacles import Box, Rectangle, Sphere

DATA = Path(__file__).parent / "data" / "environments.npz"
SEEDS = 250
DISTRIBUTIONS = ("paper", "clutter", "body", "mixed")


def scene_numbers(seed: int, dist: str) -> tuple[str, np.ndarray]:
    """``(kinds joined by '+', all numbers of the scene)`` of ``generate(seed, dist)``."""
    env = environments.generate(seed, dist)
    sc = env.scenario
    parts: list[np.ndarray] = [np.array([sc.duration, len(sc.obstacles)], dtype=float)]
    parts += [np.asarray(g.position, dtype=float) for g in sc.goals]
    for ob in sc.obstacles:
        parts.append(np.asarray(ob.center, dtype=float))
        parts.append(np.array([ob.bounding_radius]))
        if isinstance(ob, Sphere):
            parts.append(np.array([ob.radius]))
        elif isinstance(ob, Rectangle):
            parts += [np.asarray(ob.u), np.asarray(ob.v), np.asarray(ob.normal), np.asarray(ob.size)]
        elif isinstance(ob, Box):
            parts.append(np.asarray(ob.size))
        else:  # pragma: no cover - the samplers make these three only
            raise AssertionError(f"unexpected obstacle {ob!r}")
    return "+".join(env.kinds), np.concatenate(parts)


def record(path: Path = DATA) -> None:
    """Write the reference file from the code as it is (with the commit it was taken at)."""
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).parent, check=True).stdout.strip()
    out: dict[str, np.ndarray] = {"commit": np.array(commit)}
    for dist in DISTRIBUTIONS:
        kinds, nums = zip(*(scene_numbers(s, dist) for s in range(SEEDS)))
        out[f"{dist}_kinds"] = np.array(kinds)
        out[f"{dist}_lengths"] = np.array([len(x) for x in nums])
        out[f"{dist}_numbers"] = np.concatenate(nums)
    np.savez_compressed(path, **out)


@pytest.fixture(scope="module")
def reference() -> dict[str, np.ndarray]:
    with np.load(DATA) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize("dist", DISTRIBUTIONS)
def test_the_scenes_are_the_recorded_ones_bit_for_bit(reference, dist: str) -> None:
    ends = np.cumsum(reference[f"{dist}_lengths"])
    starts = ends - reference[f"{dist}_lengths"]
    flat = reference[f"{dist}_numbers"]
    for seed in range(SEEDS):
        kinds, nums = scene_numbers(seed, dist)
        assert kinds == str(reference[f"{dist}_kinds"][seed]), f"{dist} seed {seed}"
        ref = flat[starts[seed]:ends[seed]]
        # the bytes: equal values with another sign of zero would also be a change
        assert nums.shape == ref.shape and nums.tobytes() == ref.tobytes(), \
            f"{dist} seed {seed}: {np.flatnonzero(nums != ref) if nums.shape == ref.shape else nums.shape}"


def test_the_reference_is_from_before_the_samplers_were_sped_up(reference) -> None:
    assert str(reference["commit"]) == "31b5a09"


if __name__ == "__main__":
    record()
