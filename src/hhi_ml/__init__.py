"""hhi-ml: learn how a guiding hand's wrench should drive a differential-drive robot."""

__version__ = "0.1.0"
