"""The compiled engine: generated per-system code (:mod:`._codegen`), the shared step loop
(:mod:`._loop`), one module per method (:mod:`._rk45`, :mod:`._rkc`, :mod:`._multirate`,
on :mod:`._dopri5`'s step), the kernel cache (:mod:`._cache`) and the host driver
(:mod:`._engine`). The contract of a method is in :mod:`._method`."""
