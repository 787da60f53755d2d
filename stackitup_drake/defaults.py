"""The package's defaults, in one place: the API, the command line, the Diagram and the benchmarks take
their default values from here."""

CANDIDATES = 16  # K: candidate structures sampled at once per grounding, the best one kept
MAX_ITERATIONS = 4  # forward-backward iterations (ground, judge, add hidden supports) before the last resort
SEED = 0
# Torch threads for the diffusion sampling (`stackitup ground/build/simulate --threads`, benchmarks/grounding.py).
# Sampling runs many small batches: two threads are faster than one on an idle machine and far slower on a
# busy one (the threads spin against other work); see docs/benchmarks.md. The evaluation, timed against the
# paper, uses one; training keeps torch's default. A seed gives the same output for the same thread count.
SAMPLING_THREADS = 2
