"""Agents: networks and their act functions, one module per method."""
