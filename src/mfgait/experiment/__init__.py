"""Experiments: TOML configs, calibration, the learning loop over simulation and real trials."""
