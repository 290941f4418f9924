"""The seed policy (quad_env.seeds): its ranges are disjoint and its messages name the range and the other job."""

import pytest

from quad_env import seeds


def test_the_ranges_are_disjoint_ordered_and_below_the_held_out_seeds():
    ranges = list(seeds.RANGES.values())
    assert [(r.start, r.stop) for r in ranges] == [(0, 100_000), (100_000, 900_000), (900_000, 1_000_000)]
    assert all(r.step == 1 for r in ranges) and ranges[-1].stop <= seeds.HELDOUT_MIN == 10_000_000
    assert seeds.OPEN == range(0, 10_000_000)


@pytest.mark.parametrize(
    ("first", "count", "kind", "message"),
    [
        (100_000, 4, "training", None),
        (899_996, 4, "training", None),
        (10_000_000, 1, "heldout", None),
        (9_999_999, 1, "open", None),
        (899_997, 4, "training", "seeds 899,997 to 900,000 are not all in the training seeds 100,000-899,999"),
        (
            5,
            10,
            "training",
            "seeds 5 to 14 are not all in the training seeds 100,000-899,999; 5 is one of the tuning seeds 0-99,999",
        ),
        (
            10_000_001,
            1,
            "validation",
            "seed 10,000,001 is not in the validation seeds 900,000-999,999; 10,000,001 is one of the held-out seeds "
            ">= 10,000,000, which only the leaderboard uses",
        ),
        (
            9_999_999,
            2,
            "open",
            "seeds 9,999,999 to 10,000,000 are not all in the seeds 0-9,999,999 (those >= 10,000,000 are held out "
            "for the leaderboard)",
        ),
        (
            999_999,
            1,
            "heldout",
            "seed 999,999 is not in the held-out seeds >= 10,000,000; 999,999 is one of the validation seeds "
            "900,000-999,999",
        ),
    ],
)
def test_a_block_outside_its_range_names_the_range_and_the_job_it_belongs_to(first, count, kind, message):
    assert seeds.seed_problem(first, count, kind) == message
    if message is None:
        seeds.check_block(first, count, kind)
    else:
        with pytest.raises(ValueError, match="^" + message.replace("(", r"\(").replace(")", r"\)") + "$"):
            seeds.check_block(first, count, kind)


def test_an_unknown_kind_is_an_error_naming_the_kinds():
    with pytest.raises(
        ValueError, match=r"kind must be one of \['tuning', 'training', 'validation', 'open', 'heldout'\]"
    ):
        seeds.seed_problem(0, 1, "testing")
