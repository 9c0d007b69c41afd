"""The first segmentation's adjustment of HMM boundaries to a given number of segments."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from sl3.train.initial import adjust_to_count


@given(st.integers(min_value=1, max_value=60).flatmap(
    lambda n: st.tuples(st.just(n), st.sets(st.integers(1, max(1, n - 1)), max_size=n),
                        st.integers(min_value=1, max_value=n))))
def test_adjust_to_count(args: tuple[int, set[int], int]) -> None:
    n, b, k = args
    b = {x for x in b if 0 < x < n}
    out = adjust_to_count(sorted(b), n, k)
    assert len(out) == k - 1
    assert out == sorted(set(out)) and all(0 < x < n for x in out)
    if len(b) >= k - 1:
        assert set(out) <= b  # only merges: no new boundary invented
    else:
        assert b <= set(out)  # only splits: every HMM boundary kept


def test_adjust_examples() -> None:
    assert adjust_to_count([2, 3, 10], 12, 3) == [3, 10]  # the 1-action segment merges first
    assert adjust_to_count([], 10, 2) == [5]
    assert adjust_to_count([4], 8, 1) == []
