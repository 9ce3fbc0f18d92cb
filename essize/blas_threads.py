"""One BLAS/OpenMP thread per process for the command line (imported by
:mod:`essize.cli` before NumPy).

The command line spreads its work over the cores itself (:mod:`essize.workers`: the
network runs and the site programs), and its arrays are small: BLAS and OpenMP threads in
each process only compete with the pool for the same cores, so one thread per process is
the quicker (the sizing of the bundled example on a 2-core machine). A variable the user
set is kept.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
