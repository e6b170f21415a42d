"""Thin Hydra entry points: translate a composed config into calls to the science modules."""
