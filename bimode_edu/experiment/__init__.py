"""The whole experiment (reproduce) and the benchmarks."""
