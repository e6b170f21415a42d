"""Decoders from wrench to twist: data windows, splits, scalers, networks, baselines, one interface."""
