"""Files and recordings (pipeline step 1): lab files (UFF, DAQ CSV) ingested into one MCAP
recording per test, the recording's reader and writer, and repair. Storage never imports the
algorithms.
"""
