"""``python -m hhi_ml.bench [name …]`` (``make bench ARGS=…``)."""

from hhi_ml.bench import main

main()
