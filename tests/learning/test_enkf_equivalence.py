"""The EnKF step's outputs stay those of main at efe6e25 (fixture ``enkf_reference.py``).

A guard for speed work on the step (issue 15): a rewrite that performs the same floating-point
operations in the same order reproduces the outputs exactly; rtol 1e-12 leaves room only for
BLAS kernels blocking differently (a few ulps), not for reordered sums (einsum → matmul already
differs bitwise) whose differences the filter's noise draws would not hide for long.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.learning.enkf_reference import CASES, FIXTURE, run


@pytest.mark.parametrize("case", CASES)
def test_filter_outputs_match_reference(case: str) -> None:
    with np.load(FIXTURE) as z:
        expected = {k.split("/", 1)[1]: z[k] for k in z.files if k.startswith(case + "/")}
    got = run(case)
    assert sorted(got) == sorted(expected)
    for key, want in expected.items():
        assert got[key].shape == want.shape, key
        np.testing.assert_allclose(got[key], want, rtol=1e-12, atol=1e-15, err_msg=key)
