"""Hypothesis strategies over valid parameters (around lab-scale rigs)."""

from hypothesis import strategies as st

from invpend.params import Params


def params(b_zero: bool = False):
    """Valid parameters; ``b_zero`` also sets the pivot friction c to 0."""
    return st.builds(
        Params,
        M=st.floats(0.2, 5.0),
        m=st.floats(0.02, 2.0),
        b=st.just(0.0) if b_zero else st.floats(0.0, 2.0),
        l=st.floats(0.05, 1.0),
        I=st.floats(0.0, 0.05),
        g=st.floats(1.0, 20.0),
        c=st.just(0.0) if b_zero else st.one_of(st.just(0.0), st.floats(0.0, 0.05)),
    )
