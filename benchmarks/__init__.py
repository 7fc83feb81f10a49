"""Benchmarks of the bake against this machine's raster floor (see BENCHMARKS.md)."""
