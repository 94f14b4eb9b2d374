"""A mass-spring-damper chain with n = 1000 states and a force on every mass, declared from scipy.sparse
matrices with its damping as a param: the model of ``phverify study --param`` at scale.

500 masses (mass 1/4, so Q's momentum block is 4 I) joined by springs k = 4 and tied to walls at both
ends (K = 4 tridiag(-1, 2, -1), positive definite), each damped to the ground by d (R = diag(0, d I));
a force on every mass (B = [0; I], m = 500). x_0 = (1/2, 0, ..., 0) (the first mass displaced), x_N = 0,
|u| <= 10.

    phverify check examples/msd_chain_1000.py

runs every check of both schemes, turnpike included, in about 65 s here (tests/benchmarks/turnpike_1000.py
measures it). A study over the damping runs each (d, scheme, step) as one unit of the executor:

    phverify study examples/msd_chain_1000.py --steps 1 --times 10,20,40,80,160 --param d=1/2,1,2

and, to scale out, the same units on a dask.distributed cluster (``pip install -e ".[dask]"``; each
worker peaked at 3.4 GiB here, so one thread per worker process):

    dask scheduler --port 8786 &
    dask worker tcp://127.0.0.1:8786 --nworkers 2 --nthreads 1 --memory-limit 6GiB &
    phverify study examples/msd_chain_1000.py --steps 1 --times 10,20,40,80,160 --param d=1/2,1,2 \\
        --dask tcp://127.0.0.1:8786

The rows are identical whichever executor runs them (the README's Studies section).
"""
import scipy.sparse as sps
import sympy as sp

import phverify

MASSES = 500
n = 2 * MASSES
d = sp.Symbol("d")
K = 4 * (2 * sps.eye(MASSES, dtype=int) - sps.eye(MASSES, k=1, dtype=int) - sps.eye(MASSES, k=-1, dtype=int))
Z, I = sps.csr_matrix((MASSES, MASSES), dtype=int), sps.eye(MASSES, dtype=int, format="csr")
R = sp.SparseMatrix(n, n, {(i, i): d for i in range(MASSES, n)})     # sympy: its entries carry the param d

system = phverify.PHSystem.from_matrices(sps.bmat([[Z, I], [-I, Z]]), R, sps.bmat([[K, None], [None, 4 * I]]),
                                         sps.vstack([Z, I]), params={d: 1}, name=f"chain of {MASSES} masses")
x0 = [0.0] * n
x0[0] = 0.5
problem = phverify.TransitionProblem(x0=x0, xN=[0.0] * n, u_max=10, horizons=(10, 20, 40, 80, 160))
