"""Signal processing and modes (pipeline step 2): FRF estimation from a recording, modal extraction
(LSCF, ERA, LSFD), modal scaling, mode-shape expansion and their plots.
"""
