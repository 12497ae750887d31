"""A third-party structure package, as a plugin author would write it.

It is never pip-installed: ``tests/test_structures.py`` puts this folder on
``sys.path`` and simulates the installed distribution with a temporary
``*.dist-info`` directory whose ``entry_points.txt`` declares

    [robust_phri.structures]
    example-ioac = robust_phri_example_plugin:ExampleIOAC
"""

from __future__ import annotations

from robust_phri import Parameter, Structure

__all__ = ["ExampleIOAC"]


class ExampleIOAC(Structure):
    """Z_c = m_F s + b_F written only through ``_impedance`` (no affine form).

    Being the IOAC in disguise, its metrics must equal the built-in IOAC's,
    computed there by the compiled affine kernel and here by the generic
    numpy path with finite-difference Jacobians.

    Parameters (columns of θ)
    -------------------------
    m_F : kg
    b_F : N s/m
    """

    name = "example-ioac"
    description = "IOAC implemented as a non-affine plugin (test fixture)"
    parameters = (
        Parameter("m_F", "kg", 1.0, 21.0, 5.0),
        Parameter("b_F", "N s/m", 10.0, 210.0, 50.0),
    )

    def _impedance(self, s, theta):
        return theta[:, 0:1] * s[None, :] + theta[:, 1:2]
