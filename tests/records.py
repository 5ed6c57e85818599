"""Comparing engine records, shared by the tests that prove a compiled kernel equal to the
vectorised loop: integers equal, floats to 1e-9 relative (NaNs in the same places)."""

import numpy as np


def assert_same_block(compiled, vectorised) -> None:
    for key, expected in vectorised.arrays().items():
        actual = compiled.arrays()[key]
        assert actual.shape == expected.shape, key
        if expected.dtype.kind == "f":
            np.testing.assert_array_equal(np.isnan(actual), np.isnan(expected), err_msg=key)
            np.testing.assert_allclose(actual, expected, rtol=1e-9, atol=1e-12, err_msg=key)
        else:
            np.testing.assert_array_equal(actual, expected, err_msg=key)
