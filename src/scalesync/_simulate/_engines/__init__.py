"""The simulation engines: the contract (:mod:`._base`), the registry (:mod:`._registry`),
SciPy's (:mod:`._scipy`), JAX's (:mod:`._jax`) and the compiled one (:mod:`._numba`)."""
