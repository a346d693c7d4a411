"""SAVO Studio: Simulated Annealing Vascular Optimisation.

See docs/architecture.md for a tour of the layers.
"""

__version__ = "0.1.0"
