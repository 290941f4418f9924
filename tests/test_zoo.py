"""rl-zoo3: configs/zoo/ppo.yml trains a residual PPO agent through quad_env.wrappers.ResidualWrapper.

The smoke run is tiny (2 envs, 64-step rollouts, 256 env steps, no evaluation, no TensorBoard), in a subprocess,
exactly as the README's command but for the size options.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

pytest.importorskip("rl_zoo3")
pytest.importorskip("stable_baselines3")

from quad_env.wrappers import ResidualWrapper  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
ZOO = REPO / "configs" / "zoo" / "ppo.yml"
ENV_ID = "QuadSO3Track-v0"


def zoo_hyperparams() -> dict:
    return yaml.safe_load(ZOO.read_text())[ENV_ID]


def test_zoo_config_names_the_residual_wrapper():
    """The file rl-zoo3 reads: the env id key, the wrapper as a dotted name with its kwargs (the base controller a
    "module:attr" string), normalization, a small budget; the wrapper builds from exactly those kwargs."""
    params = zoo_hyperparams()
    [entry] = params["env_wrapper"]
    [(name, kwargs)] = entry.items()
    assert name == "quad_env.wrappers.ResidualWrapper"
    assert kwargs["base"] == "baselines.pd_compensator:PDCompensator"
    assert params["normalize"] is True and params["n_envs"] >= 1 and params["n_timesteps"] <= 1_000_000
    env = ResidualWrapper(gym.make(ENV_ID), **kwargs)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (15 + 3 * kwargs["include_base_action"] + 6 * kwargs["history"],)
    assert env.step(np.zeros(3, np.float32))[0].shape == obs.shape


def test_rl_zoo3_trains_a_residual_agent(tmp_path):
    """``python -m rl_zoo3.train --algo ppo --env QuadSO3Track-v0 --gym-packages quad_env --conf-file
    configs/zoo/ppo.yml``, shrunk: a model and its VecNormalize statistics are saved, and the model takes the
    wrapped observation (raw + base action)."""
    from stable_baselines3 import PPO

    argv = [
        sys.executable, "-m", "rl_zoo3.train",
        "--algo", "ppo", "--env", ENV_ID, "--gym-packages", "quad_env", "--conf-file", str(ZOO),
        "-f", str(tmp_path), "-n", "256", "--eval-freq", "-1", "--seed", "100000", "--num-threads", "1",
        "--verbose", "0", "--env-kwargs", "max_episode_steps:64",
        "-params", "n_envs:2", "n_steps:64", "batch_size:64", "n_epochs:1",
    ]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    done = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    run = tmp_path / "ppo" / f"{ENV_ID}_1"
    assert (run / f"{ENV_ID}.zip").is_file() and (run / ENV_ID / "vecnormalize.pkl").is_file()
    model = PPO.load(run / f"{ENV_ID}.zip", device="cpu")
    assert model.num_timesteps == 256 and model.observation_space.shape == (18,)
    assert (run / "0.monitor.csv").read_text().count("\n") == 2 + 2  # header lines + two 64-step episodes
    assert not (tmp_path / "runs").exists() and not list(tmp_path.glob("**/events.out.tfevents.*"))
