"""The a-priori finite element model of a beam with piezoceramic patches (pipeline step 3's
starting point): the TOML description, Euler-Bernoulli/Hermite assembly, the patches'
electromechanical constants, conditioning, reduction, calibration and the StructuralModel file.
"""
