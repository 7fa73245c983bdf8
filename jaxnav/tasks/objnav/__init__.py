"""The embodied object-goal navigation task: actor-critic agents (A2C, PPO) that learn in the batched MJX houses."""
