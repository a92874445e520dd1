"""Which frames a project holds back: stable per key, never all or none of a small set."""

from __future__ import annotations

import hashlib

import pytest

from sane.errors import InputError
from sane.segmentation.holdout import held_back, hold_value

KEYS = [f"scene-{s}/{f:06d}" for s in range(4) for f in range(50)]


def test_the_rule_is_the_documented_hash():
    key, seed = "kitti-0001/000042", 7
    u = int.from_bytes(hashlib.sha256(b"7:kitti-0001/000042").digest()[:8], "big") / 2**64
    assert hold_value(key, seed) == u
    assert (key in held_back(KEYS + [key], u + 1e-9, seed)) and key not in held_back(KEYS + [key], u, seed)


def test_share_and_seed():
    held = held_back(KEYS, 0.2, seed=0)
    assert held <= set(KEYS)
    assert 0.1 < len(held) / len(KEYS) < 0.3
    assert held == held_back(list(reversed(KEYS)), 0.2, seed=0)  # order does not matter
    assert held != held_back(KEYS, 0.2, seed=1)
    assert held_back(KEYS, 0.0, seed=0) == set()


def test_adding_keys_moves_no_other_key():
    before = held_back(KEYS, 0.25, seed=3)
    more = KEYS + [f"scene-9/{f:06d}" for f in range(100)]
    after = held_back(more, 0.25, seed=3)
    assert after & set(KEYS) == before


def test_a_small_set_keeps_one_of_each():
    two = ["a/0", "a/1"]
    assert len(held_back(two, 0.01, seed=0)) == 1  # the rule alone would likely hold none
    assert len(held_back(two, 0.999, seed=0)) == 1  # ... or both
    assert held_back(["only/0"], 0.999, seed=0) <= {"only/0"}
    assert held_back([], 0.5, seed=0) == set()


@pytest.mark.parametrize("share", [1.0, -0.1, 1.5, "0.2", None, True])
def test_bad_share_is_refused(share):
    with pytest.raises(InputError, match="share"):
        held_back(KEYS, share, seed=0)
