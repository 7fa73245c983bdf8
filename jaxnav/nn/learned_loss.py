"""SAVN's learned interaction loss (Wortsman et al. 2019): a temporal conv net over the last k steps' LSTM hidden
state ⊕ action probabilities, the L2 norm of its output. The k steps are the input channels and the convolution
runs along the feature axis (as allenai/savn's `Conv1d(k, 10, 2)`, `Conv1d(10, 1, 2, dilation=2)`)."""

import jax
import jax.numpy as jnp

from jaxnav.nn.layers import Layer

CHANNELS = 10  # the first convolution's output channels (savn)


def _conv_init(key, out_ch: int, in_ch: int):
  """PyTorch's Conv1d default: weights and bias uniform in ±1/sqrt(in_ch · kernel), kernel 2."""
  k_w, k_b = jax.random.split(key)
  bound = 1.0 / jnp.sqrt(in_ch * 2.0)
  return {
    "w": jax.random.uniform(k_w, (2, out_ch, in_ch), minval=-bound, maxval=bound),
    "b": jax.random.uniform(k_b, (out_ch,), minval=-bound, maxval=bound),
  }


def _conv(p, x, dilation: int):
  """Kernel-2 dilated convolution along the last axis: x (in_ch, F) -> (out_ch, F − dilation)."""
  return p["w"][0] @ x[:, :-dilation] + p["w"][1] @ x[:, dilation:] + p["b"][:, None]


def learned_loss(steps: int) -> Layer:
  """init(key) -> params; apply(params, x (steps, F)) -> () the loss, ‖conv2(leaky(conv1(x)))‖₂."""

  def init(key):
    k1, k2 = jax.random.split(key)
    return {"conv1": _conv_init(k1, CHANNELS, steps), "conv2": _conv_init(k2, 1, CHANNELS)}

  def apply(params, x):
    y = jax.nn.leaky_relu(_conv(params["conv1"], x, 1))
    y = _conv(params["conv2"], y, 2)
    return jnp.sqrt(jnp.sum(jnp.square(y)) + 1e-12)  # the ε keeps the gradient finite at 0

  return Layer(init, apply)
