"""Adapters to other libraries' interfaces; each imported on demand (brax pulls in flax and optax)."""
