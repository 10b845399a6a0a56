"""Benchmarks of the predictor node's tick (``stgnit-bench``): latency, edge radius, flood; their synthetic crowd."""
