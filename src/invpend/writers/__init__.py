"""Writers of results, at the top beside the CLI: all-or-nothing result folders (``outputs``), a
run's files (``run_outputs``), JSON-able results (``serialize``) and gains for firmware (``export``).

Input files are read by :mod:`invpend.readers` (a leaf every layer may import)."""
