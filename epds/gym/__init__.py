"""Take-off scheduling as a Gymnasium environment, for learned schedulers set against EPDS.

Importing the package registers ``skyway/TakeoffScheduling-v0``; ``gymnasium.make`` finds it
without an import when named ``epds.gym:skyway/TakeoffScheduling-v0``.

- :mod:`~epds.gym.env`: the environment, its actions and reward;
- :mod:`~epds.gym.observation`: the observation's layout;
- :mod:`~epds.gym.decisions`: the delivery simulation stopped at each take-off decision;
- :mod:`~epds.gym.policies`: the reference policies (EPDS, the no-prediction regimes, the
  oracle, random, a trained one) and their evaluation over seeds (``epds policy-eval``);
- :mod:`~epds.gym.train`: a small policy-gradient example in torch;
- :mod:`~epds.gym.config`: ``configs/gym.toml`` and the scenario files ``configs/gym/``.
"""

from gymnasium.envs.registration import register, registry

ENV_ID = "skyway/TakeoffScheduling-v0"

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="epds.gym.env:TakeoffSchedulingEnv")

__all__ = ["ENV_ID"]
