"""Example plugin methods for `python -m benchmark.run --method package.module:ClassName`."""
