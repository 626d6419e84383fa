"""The risk analysis' defaults, shared by `stlmission risk`, sweep configs and the API:
the paper's K = 15,000 realisations per level, beta in {0.7, 0.8, 0.9}, delta = 0.01."""

SAMPLES = 15000
BETAS: tuple[float, ...] = (0.7, 0.8, 0.9)
DELTA = 0.01
