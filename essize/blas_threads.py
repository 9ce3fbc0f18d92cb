"""One BLAS/OpenMP thread per process for the command line (imported by
:mod:`essize.cli` before NumPy).

The command line spreads its work over the cores itself (:mod:`essize.workers`: the
network runs and the site programs), and its arrays are small: BLAS and OpenMP threads in
each process only compete with the pool for the same cores. Measured on the 2-core
benchmark machine, ``essize size configs/example-metro.yaml`` took 54.1-59.5 s with one
thread against 65.1-72.4 s with the libraries' defaults (runs alternated). A variable the
user set is kept.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
