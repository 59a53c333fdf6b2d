"""Identification (pipeline step 3): the equation-error update of M, C, K and the identification of
a recording into a model file.
"""
