"""Benchmarks: `python -m jaxnav.bench env|keys|maml|maml-sinusoid|devices` (see __main__)."""
