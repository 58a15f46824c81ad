"""The benchmarks (``bench.py``, ``cluster.py``) and their quick parameters (``quick``)."""
