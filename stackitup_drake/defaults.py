"""The package's defaults, in one place: the API, the command line, the Diagram and the benchmarks take
their default values from here."""

CANDIDATES = 16  # K: candidate structures sampled at once per grounding, the best one kept
MAX_ITERATIONS = 4  # forward-backward iterations (ground, judge, add hidden supports) before the last resort
SEED = 0
