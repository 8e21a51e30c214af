"""Experiments: run folders, metrics from SITL truth, figures, and the campaign runner built on them."""
