"""Monte-Carlo robustness and parameter sweeps on the compiled engine, local or on Dask.

An edge package: it may import everything below it and is imported by nothing in the core.
"""
