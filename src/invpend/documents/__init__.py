"""Documents: the Problem 4 study (``problem4``), the derivation document
(``derivation``) and the report (``report``)."""
