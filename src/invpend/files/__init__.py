"""Files: reading input files (``readers``), all-or-nothing result folders
(``outputs``), JSON-able results (``serialize``) and gains for firmware (``export``)."""
