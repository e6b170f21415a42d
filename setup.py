"""Only what pyproject.toml cannot say: the top-level conf/ (the one config tree, what a lab edits)
becomes the package hhi_ml.conf inside the wheel, beside the packages found in src/ (namespace
ones too: hhi_ml.sim has no __init__.py)."""

from setuptools import find_namespace_packages, setup

setup(packages=[*find_namespace_packages("src", include=["hhi_ml*"]), "hhi_ml.conf"],
      package_dir={"": "src", "hhi_ml.conf": "conf"})
