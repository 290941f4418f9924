"""Config defaults against library defaults: a config section's fields are keyword arguments of the code that
the trainer passes them to, and what a config leaves out must default to what that code's own signature says,
field by field (read with inspect), but for the differences named in DIFFERENT with their reasons. The residual's
options are one model (quad_env.residual.ResidualOptions) that the config section extends and the wrappers
validate their keyword arguments with: their defaults are the same by construction, and checked here too."""

from __future__ import annotations

import inspect

import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import VecNormalize  # noqa: E402

from quad_env.residual import ResidualOptions  # noqa: E402
from quad_env.vector_env import QuadSO3TrackVectorEnv  # noqa: E402
from quad_env.wrappers import ResidualActionWrapper, ResidualTransform, ResidualWrapper  # noqa: E402
from train.config import NormalizeConfig, ResidualConfig, RewardConfig  # noqa: E402
from train.envs import TrainingReward  # noqa: E402

TARGETS = [
    (RewardConfig, TrainingReward, {}),  # the training reward (train.env_stack's training stack)
    (ResidualConfig, ResidualActionWrapper, {}),  # the training env's residual (train.env_stack.residual_args)
    (ResidualConfig, ResidualTransform, {}),  # a run's policy on raw observations (make_residual_transform)
    (ResidualConfig, ResidualWrapper, {}),  # the single-env residual wrapper (rl-zoo3's env_wrapper)
    (NormalizeConfig, VecNormalize, {"obs": "norm_obs", "reward": "norm_reward"}),  # (make_training_env)
]
"""(config section, the callable its fields are passed to, {field: keyword} where the names differ)."""

NOT_KEYWORDS = {
    (ResidualConfig, "entrant"): "names a suite entrant, whose policy and kwargs fill base and base_kwargs",
    (ResidualConfig, "suite"): "the suite whose entrant `entrant` names",
    **{
        (ResidualConfig, name): "a residual option (quad_env.residual.ResidualOptions): a keyword of the wrappers' "
        "**options, checked in test_the_residual_options_are_declared_once"
        for name in ResidualOptions.model_fields
    },
}
"""Fields that are no keyword argument of any target, and what they are instead."""

DIFFERENT = {
    (RewardConfig, "effort", TrainingReward): "the wrapper's defaults give the env's own reward back (tracking "
    "'error', effort 'action': the env's terms); a config's reward section trains with the residual's penalty, on "
    "the policy's share of the torque, not on the base's",
    (ResidualConfig, "base", ResidualActionWrapper): "no base in the library is a zero base action (the residual is "
    "the action); a config's residual section without base or entrant flies the default suite's best classical "
    "entrant (train.sections.DEFAULT_ENTRANT)",
    (ResidualConfig, "base", ResidualTransform): "as for ResidualActionWrapper: no base is a zero base action",
    (ResidualConfig, "base", ResidualWrapper): "as for ResidualActionWrapper: no base is a zero base action",
    (ResidualConfig, "base_kwargs", ResidualWrapper): "the default entrant's kwargs go with the default base",
    (NormalizeConfig, "gamma", VecNormalize): "None in the config is the algorithm's discount (the return that "
    "VecNormalize scales rewards by is the one the algorithm optimizes); VecNormalize's own default is 0.99",
}
"""(section, field, target) whose config default differs from the library's, on purpose or kept for now: why."""


def _pairs() -> list[tuple[type, str, object, str]]:
    """Every (section, field, target, keyword) of TARGETS whose field is a keyword argument of the target."""
    pairs = []
    for section, target, renames in TARGETS:
        params = inspect.signature(target).parameters
        for field in section.model_fields:
            keyword = renames.get(field, field)
            if keyword in params:
                pairs.append((section, field, target, keyword))
    return pairs


PAIRS = _pairs()


@pytest.mark.parametrize(
    ("section", "field", "target", "keyword"),
    PAIRS,
    ids=[f"{s.__name__}.{f}-{t.__name__}.{k}" for s, f, t, k in PAIRS],
)
def test_a_config_default_is_the_librarys(section, field, target, keyword):
    """The default of a config that leaves ``field`` out (the section built with no keys, as a config file without
    them is) equals the target's default for the keyword, unless DIFFERENT says why not (and then they differ)."""
    ours = getattr(section(), field)
    theirs = inspect.signature(target).parameters[keyword].default
    assert theirs is not inspect.Parameter.empty, f"{target.__name__}.{keyword} has no default"
    if (section, field, target) in DIFFERENT:
        assert ours != theirs, f"{section.__name__}.{field} now agrees with {target.__name__}: drop it from DIFFERENT"
    else:
        assert ours == theirs, f"{section.__name__}.{field} = {ours!r}, {target.__name__}({keyword}={theirs!r})"


def test_every_field_of_the_sections_is_checked_or_named():
    """Each field of a section in TARGETS is a keyword of some target or in NOT_KEYWORDS, and every exception
    names a pair that the walk visits: no field escapes the check and no exception is stale."""
    visited = {(s, f) for s, f, _, _ in PAIRS}
    for section in {s for s, _, _ in TARGETS}:
        for field in section.model_fields:
            assert ((section, field) in visited) != ((section, field) in NOT_KEYWORDS), f"{section.__name__}.{field}"
    assert set(DIFFERENT) <= {(s, f, t) for s, f, t, _ in PAIRS}
    # the default every test of the reward passes explicitly, and the defaults of the residual everyone relies on
    assert {(s, f) for s, f, t, _ in PAIRS if t is TrainingReward} == {
        (RewardConfig, name) for name in ("tracking", "e0", "effort", "effort_weight", "paired")
    }
    assert {f for s, f, t, _ in PAIRS if t is ResidualActionWrapper} == {"base"}


def test_the_residual_options_are_declared_once():
    """The config's residual section is ResidualOptions plus the base's fields, and a wrapper given no options has
    ResidualOptions' defaults: a config that leaves an option out trains with what the wrappers default to."""
    assert issubclass(ResidualConfig, ResidualOptions)
    defaults = ResidualOptions()
    assert ResidualConfig().option_values() == defaults.option_values()
    assert ResidualTransform().options == defaults
    assert ResidualActionWrapper(QuadSO3TrackVectorEnv(1)).transform.options == defaults
    assert set(ResidualConfig.model_fields) - set(ResidualOptions.model_fields) == {
        "base", "base_kwargs", "entrant", "suite"
    }  # fmt: skip
