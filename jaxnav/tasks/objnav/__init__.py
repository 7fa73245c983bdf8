"""The embodied object-goal navigation task in the batched MJX houses (today: its random-agent baseline)."""
