"""Matrix-product size below which OpenBLAS stays on one thread (GRNN and its k-means)."""

from __future__ import annotations

# OpenBLAS runs a matrix product of M*N*K multiply-adds on floor(M*N*K / 2^18) threads. The
# products here are thin (K = d + 2 or N = 1 + 2k), memory-bound and short, so a second thread
# gains little and its hand-off costs much: on a loaded machine (2 shared cores) threaded calls
# measured 10-40x slower. Batches are kept below this size, where OpenBLAS stays on one thread.
BLAS_ONE_THREAD_MNK = 2**19
