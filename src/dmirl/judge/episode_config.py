"""What the judge app needs of an episode study's configuration, below the study itself.

The environment (:func:`make_env`), the learner's MDP (:func:`episode_mdp`) and the
page's view of the configuration (:func:`public_episode_config`); building a study is
:mod:`dmirl.judge.episode_study`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["episode_mdp", "make_env", "public_episode_config"]


def make_env(env_id: str, env_kwargs=None, render: bool = True):
    """``gymnasium.make(env_id, render_mode="rgb_array", **env_kwargs)`` with clear errors."""
    try:
        import gymnasium as gym
    except ImportError:
        raise ValueError("--env: episode studies need the gym extra: pip install "
                         "'dmirl[gym]'") from None
    kwargs = dict(env_kwargs or {})
    if render:
        kwargs["render_mode"] = "rgb_array"
    try:
        return gym.make(env_id, **kwargs)
    except gym.error.Error as exc:
        raise ValueError(f"--env: {env_id}: {exc}") from None
    except (TypeError, ImportError, ModuleNotFoundError) as exc:
        raise ValueError(f"--env {env_id} / --env-kwargs: {exc}") from None


def episode_mdp(config: dict, Phi: np.ndarray, gamma: float):
    """The learner's MDP of an episode study, and the true reward on it.

    Returns
    -------
    mdp : TabularMDP
        The environment's model (``terminal="sink"``: ``nS + 1`` states) when the
        observations are Discrete and the model is readable; otherwise every state
        absorbs into itself (one action): a fit of ``w`` on ``psi`` needs no dynamics.
    sink : bool
        Whether ``mdp`` has the extra end state.
    """
    from ..mdp import TabularMDP

    S = Phi.shape[0]
    if config.get("observations") == "discrete":
        try:
            from ..integrations.gym import mdp_from_gymnasium

            env = make_env(config["env_id"], config.get("env_kwargs"), render=False)
            mdp = mdp_from_gymnasium(env, features=Phi, gamma=gamma)
            return mdp, mdp.n_states == S + 1
        except (ValueError, ImportError, AttributeError, TypeError):
            pass  # no readable model: fall back to the model-free MDP
    return TabularMDP(np.arange(S)[None, :], Phi, gamma), False


def public_episode_config(config: dict) -> dict:
    """What the judge's page needs of an episode study."""
    return {"kind": "episodes", "env_id": config["env_id"], "fps": float(config["fps"]),
            "frame_width": int(config["frame_width"]),
            "frame_height": int(config["frame_height"])}
