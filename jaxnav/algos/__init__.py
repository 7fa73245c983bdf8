"""Learning algorithms as pure loss / update functions."""
