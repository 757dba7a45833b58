"""EKF monocular V-SLAM (inverse-depth MonoSLAM) and the camera capture node.

The filter's matrices are small (at most a few hundred rows), so multi-threaded BLAS only adds
thread contention on a busy machine; default to one BLAS thread unless the user set it.
"""
import os

for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')
