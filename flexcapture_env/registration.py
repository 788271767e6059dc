"""Registration of the FlexCapture environments with Gymnasium.

Gymnasium 1.x has no plugin entry points: ``flexcapture_env/__init__.py`` calls
:func:`register_envs`, so ``gym.make("flexcapture_env:FlexCapture-v0")`` works in a fresh
interpreter (the ``module:`` prefix imports the package first).

* ``FlexCapture-v0``: config ``three_link`` (10 ms control period);
* ``FlexCapturePaper-v0``: config ``paper_2link`` (2 ms control period).

``max_episode_steps`` is the longest mission of the default options: the planned approach to the
farthest handle of the default randomisation box, plus the capture timeout and the
stabilisation, over the control period (``capture_env.max_episode_steps_for``); the env also
truncates by itself at each episode's own time limit. Both ids have a ``vector_entry_point``
(``FlexCaptureVectorEnv``).
"""
from __future__ import annotations

import gymnasium

ENTRY_POINT = "flexcapture_env.envs.capture_env:FlexCaptureEnv"
VECTOR_ENTRY_POINT = "flexcapture_env.envs.vector_env:FlexCaptureVectorEnv"
#: id -> config name
ENV_CONFIGS = {"FlexCapture-v0": "three_link", "FlexCapturePaper-v0": "paper_2link"}


def register_envs() -> None:
    """Register ``FlexCapture-v0`` and ``FlexCapturePaper-v0`` (idempotent)."""
    from flexcapture_env.envs.capture_env import max_episode_steps_for

    for env_id, config in ENV_CONFIGS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point=ENTRY_POINT,
            vector_entry_point=VECTOR_ENTRY_POINT,
            max_episode_steps=max_episode_steps_for(config=config),
            kwargs={"config": config},
        )
