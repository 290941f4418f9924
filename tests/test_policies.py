"""Tests of train.policies: the asymmetric actor-critic (the actor blind to the privileged entries, the critic not)
and the padding helper for deploying its actor."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from quad_env.core import OBS_LAYOUT, PRIVILEGED_LAYOUT
from train.policies import ActorMask, AsymmetricActorCriticPolicy, pad_critic_inputs
from train.sb3_vec import make_sb3_vec_env

# quad_env's observation (15), and with privileged=True (J, J_dot, disturbance, rotor efficiencies appended: 34)
ACTOR_DIM = max(s.stop for s in OBS_LAYOUT.values())
OBS_DIM = max(s.stop for s in PRIVILEGED_LAYOUT.values())


def _policy(obs_dim=OBS_DIM, actor_dim=ACTOR_DIM, **kwargs) -> AsymmetricActorCriticPolicy:
    obs = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
    act = spaces.Box(-1.0, 1.0, (3,), np.float32)
    return AsymmetricActorCriticPolicy(obs, act, lambda _: 3e-4, actor_dim=actor_dim, **kwargs)


def _with_new_critic_inputs(obs: th.Tensor, rng: np.random.Generator) -> th.Tensor:
    other = obs.clone()
    other[:, ACTOR_DIM:] = th.as_tensor(rng.normal(0.0, 10.0, (obs.shape[0], OBS_DIM - ACTOR_DIM)), dtype=obs.dtype)
    return other


def test_actor_ignores_the_critic_only_entries_and_the_critic_does_not():
    th.manual_seed(0)
    rng = np.random.default_rng(0)
    policy = _policy(net_arch={"pi": [32, 32], "vf": [32, 32]})
    obs = th.as_tensor(rng.normal(size=(16, OBS_DIM)), dtype=th.float32)
    other = _with_new_critic_inputs(obs, rng)
    with th.no_grad():
        d1, d2 = policy.get_distribution(obs).distribution, policy.get_distribution(other).distribution
        assert th.equal(d1.mean, d2.mean) and th.equal(d1.stddev, d2.stddev)
        v1, v2 = policy.predict_values(obs), policy.predict_values(other)
        assert not th.allclose(v1, v2)
        actions = th.as_tensor(rng.uniform(-1, 1, (16, 3)), dtype=th.float32)
        va, la, ea = policy.evaluate_actions(obs, actions)
        vb, lb, eb = policy.evaluate_actions(other, actions)
        assert th.equal(la, lb) and th.equal(ea, eb) and not th.allclose(va, vb)
        assert th.equal(va, v1)
        forward_actions, forward_values, _ = policy(obs, deterministic=True)
        assert th.equal(forward_actions, d1.mean) and th.equal(forward_values, v1)
    a1, _ = policy.predict(obs.numpy(), deterministic=True)
    a2, _ = policy.predict(other.numpy(), deterministic=True)
    np.testing.assert_array_equal(a1, a2)
    # even an infinite critic-only entry leaves the actor as it is
    broken = obs.clone()
    broken[:, -1] = float("inf")
    with th.no_grad():
        assert th.equal(policy.get_distribution(broken).distribution.mean, d1.mean)


def test_no_gradient_of_the_actor_flows_into_the_critic_only_entries():
    th.manual_seed(1)
    policy = _policy()
    obs = th.randn(8, OBS_DIM, requires_grad=True)
    actions = th.rand(8, 3) * 2 - 1
    log_prob = policy.get_distribution(obs).log_prob(actions)
    (-log_prob.mean()).backward()
    assert th.all(obs.grad[:, ACTOR_DIM:] == 0)
    assert th.any(obs.grad[:, :ACTOR_DIM] != 0)
    # the actor's first layer gets no gradient on the critic-only columns; the critic's does
    policy.zero_grad()
    obs = th.randn(8, OBS_DIM)
    values, log_prob, _ = policy.evaluate_actions(obs, actions)
    (-log_prob.mean()).backward()
    pi_first = policy.mlp_extractor.policy_net[0].weight.grad
    assert th.all(pi_first[:, ACTOR_DIM:] == 0) and th.any(pi_first[:, :ACTOR_DIM] != 0)
    assert policy.mlp_extractor.value_net[0].weight.grad is None  # the actor's loss does not reach the critic
    policy.zero_grad()
    policy.predict_values(obs).sum().backward()
    assert th.any(policy.mlp_extractor.value_net[0].weight.grad[:, ACTOR_DIM:] != 0)


def test_structure_and_optimizer():
    policy = _policy()
    assert isinstance(policy, ActorCriticPolicy) and not policy.share_features_extractor
    assert isinstance(policy.pi_features_extractor, ActorMask)
    assert policy.features_extractor is policy.pi_features_extractor
    assert not isinstance(policy.vf_features_extractor, ActorMask)
    assert policy.pi_features_extractor.features_dim == policy.vf_features_extractor.features_dim == OBS_DIM
    assert not list(policy.pi_features_extractor.parameters())  # the mask adds no parameters
    trainable = {id(p) for p in policy.parameters() if p.requires_grad}
    in_optimizer = {id(p) for g in policy.optimizer.param_groups for p in g["params"]}
    assert trainable == in_optimizer and trainable
    assert "keep" not in "".join(policy.state_dict())  # the mask is rebuilt from actor_dim, not saved
    assert policy._get_constructor_parameters()["actor_dim"] == ACTOR_DIM


class _Linear(BaseFeaturesExtractor):
    """A features extractor with parameters, to check the mask keeps them trainable."""

    def __init__(self, observation_space, features_dim=8):
        super().__init__(observation_space, features_dim)
        self.linear = th.nn.Linear(observation_space.shape[0], features_dim)

    def forward(self, obs):
        return self.linear(obs)


def test_an_extractor_with_parameters_stays_in_the_optimizer():
    policy = _policy(features_extractor_class=_Linear)
    inner = policy.pi_features_extractor.inner
    assert isinstance(inner, _Linear) and inner is not policy.vf_features_extractor
    in_optimizer = {id(p) for g in policy.optimizer.param_groups for p in g["params"]}
    assert {id(p) for p in policy.parameters()} == in_optimizer
    assert {id(p) for p in inner.parameters()} <= in_optimizer
    obs = th.randn(4, OBS_DIM, requires_grad=True)
    policy.get_distribution(obs).distribution.mean.sum().backward()
    assert th.all(obs.grad[:, ACTOR_DIM:] == 0) and inner.linear.weight.grad is not None


@pytest.mark.parametrize("actor_dim", [0, -1, OBS_DIM + 1, 2.5, True, None])
def test_bad_actor_dim_is_refused(actor_dim):
    with pytest.raises(ValueError, match="actor_dim"):
        _policy(actor_dim=actor_dim)


def test_other_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="share_features_extractor"):
        _policy(share_features_extractor=True)
    act = spaces.Box(-1.0, 1.0, (3,), np.float32)
    with pytest.raises(ValueError, match="1-D Box"):
        AsymmetricActorCriticPolicy(spaces.Box(-1, 1, (3, 4)), act, lambda _: 3e-4, actor_dim=2)
    with pytest.raises(TypeError, match="actor_dim"):
        AsymmetricActorCriticPolicy(spaces.Box(-1, 1, (4,)), act, lambda _: 3e-4)  # required
    _policy(actor_dim=OBS_DIM)  # the actor may see everything


def test_ppo_learns_saves_and_loads(tmp_path):
    env = make_sb3_vec_env("QuadSO3Track-Nominal-v0", n_envs=4, seed=0, privileged=True)
    try:
        assert env.observation_space.shape == (OBS_DIM,)
        model = PPO(
            AsymmetricActorCriticPolicy,
            env,
            n_steps=16,
            batch_size=32,
            n_epochs=2,
            seed=0,
            device="cpu",
            policy_kwargs={"actor_dim": ACTOR_DIM, "net_arch": {"pi": [16], "vf": [16]}},
        )
        before = {k: v.clone() for k, v in model.policy.state_dict().items()}
        model.learn(total_timesteps=2 * 16 * 4)  # 2 rollouts
        assert model.num_timesteps == 128
        after = model.policy.state_dict()
        assert any(not th.equal(before[k], after[k]) for k in before)  # it trained
        pi_first = after["mlp_extractor.policy_net.0.weight"]
        assert th.equal(pi_first[:, ACTOR_DIM:], before["mlp_extractor.policy_net.0.weight"][:, ACTOR_DIM:])

        obs = env.reset()
        actions, _ = model.predict(obs, deterministic=True)
        model.save(tmp_path / "model.zip")
        loaded = PPO.load(tmp_path / "model.zip", device="cpu")
        assert isinstance(loaded.policy, AsymmetricActorCriticPolicy) and loaded.policy.actor_dim == ACTOR_DIM
        np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
        # the policy's own save/load rebuilds it from its constructor parameters
        model.policy.save(tmp_path / "policy.pt")
        alone = AsymmetricActorCriticPolicy.load(tmp_path / "policy.pt", device="cpu")
        assert alone.actor_dim == ACTOR_DIM
        np.testing.assert_array_equal(alone.predict(obs, deterministic=True)[0], actions)
        # deployed on the actor's entries only, padded
        padded = pad_critic_inputs(obs[:, :ACTOR_DIM], OBS_DIM)
        np.testing.assert_array_equal(loaded.predict(padded, deterministic=True)[0], actions)
        # and it trains on from the saved state (optimizer included)
        resumed = PPO.load(tmp_path / "model.zip", env=env, device="cpu")
        resumed.learn(total_timesteps=16 * 4, reset_num_timesteps=False)
        assert resumed.num_timesteps == 192
    finally:
        env.close()


def test_pad_critic_inputs():
    obs = np.arange(6, dtype=np.float32).reshape(2, 3)
    out = pad_critic_inputs(obs, 5)
    assert out.shape == (2, 5) and out.dtype == np.float32
    np.testing.assert_array_equal(out, [[0, 1, 2, 0, 0], [3, 4, 5, 0, 0]])
    np.testing.assert_array_equal(pad_critic_inputs(obs[0], 4), [0, 1, 2, 0])
    assert pad_critic_inputs(obs, 3).shape == (2, 3)
    for bad in (2, 2.0, True):
        with pytest.raises(ValueError, match="total_dim"):
            pad_critic_inputs(obs, bad)
    with pytest.raises(ValueError, match="shape"):
        pad_critic_inputs(obs[None], 5)
