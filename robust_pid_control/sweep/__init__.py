"""Sweeps: many offline closed loops over a design of factors, their rows and statistical report (``sweep``)."""
