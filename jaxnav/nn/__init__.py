"""Pure-JAX networks: generic layers (`layers`) and the navigation actor-critic (`actor_critic`)."""

from jaxnav.nn.layers import Layer, dense, gcn, gcn_norm, glorot, lstm, mlp

__all__ = ["Layer", "dense", "gcn", "gcn_norm", "glorot", "lstm", "mlp"]
