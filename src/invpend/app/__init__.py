"""The application layer, above :mod:`invpend.design` and :mod:`invpend.sim`: a spec becomes a
runnable scenario (``scenarios``: design once, assemble the loop), a scenario is run end to end
(``runner``) and many runs are planned, run and summarised (``sweeps``)."""
