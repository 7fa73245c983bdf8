"""RoomNav (BRM, Wu et al. 2019): the sub-policy, Bayesian relational memory, its baselines and the study."""
