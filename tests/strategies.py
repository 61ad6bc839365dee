"""Hypothesis strategies over valid parameters (around lab-scale rigs).

Friction and inertia are either exactly zero or physically sized: a
coefficient 1e-13 times smaller than the largest one in a transfer function
is treated as round-off (models/transfer.py), so b = 1e-300 is not a model
anyone builds and not one these tests claim to cover.
"""

from hypothesis import strategies as st

from invpend.params import Params


def params(b_zero: bool = False):
    """Valid parameters; ``b_zero`` also sets the pivot friction c to 0."""
    return st.builds(
        Params,
        M=st.floats(0.2, 5.0),
        m=st.floats(0.02, 2.0),
        b=st.just(0.0) if b_zero else st.one_of(st.just(0.0), st.floats(1e-3, 2.0)),
        l=st.floats(0.05, 1.0),
        I=st.one_of(st.just(0.0), st.floats(1e-5, 0.05)),
        g=st.floats(1.0, 20.0),
        c=st.just(0.0) if b_zero else st.one_of(st.just(0.0), st.floats(1e-4, 0.05)),
    )
