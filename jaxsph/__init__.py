"""jaxsph: differentiable SPH of van der Waals fluids in pure JAX."""

__version__ = "0.1.0"
