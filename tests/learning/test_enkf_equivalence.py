"""The EnKF step's outputs stay those of main at efe6e25 (fixture ``enkf_reference.py``).

A guard for speed work on the step (issue 15): a rewrite must perform the same arithmetic.
Bitwise equality is out of reach across machines: another CPU's BLAS kernels round differently
(the fixture was written on another machine), and over 700 filter steps that grew to 2.3e-10
relative on the 2-core CI kind of machine, an AVX-512 Xeon (2026-12-17). rtol 1e-8 leaves room
for that and still fails any change of the filter's equations, noise draws or their order of use.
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
        np.testing.assert_allclose(got[key], want, rtol=1e-8, atol=1e-12, err_msg=key)
