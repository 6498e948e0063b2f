"""The EnKF step's outputs are unchanged by the issue-15 speed-up (fixture from main's code).

The restructured step performs the same floating-point operations in the same order (only
preallocated outputs replace temporaries), so the outputs must agree exactly; a tolerance of a
few ulps (rtol 1e-12) is allowed for BLAS kernels that pick a different blocking for an
output array they did not allocate themselves.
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
