"""``python -m pipeline.bench``: see :mod:`pipeline.bench.timing`."""

from pipeline.bench.timing import main

main()
