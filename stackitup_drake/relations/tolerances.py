"""Named tolerances of the relation classifiers (appendix A of the paper).

Every length tolerance is relative to the blocks it compares (a fraction of the smaller extent along the
axis in question), so the same classifiers work on sketch boxes in pixels, rough boxes in any unit, and
grounded structures in metres.
"""

# Contact / alignment tolerance: two faces "meet", two edges or centres "line up", when they differ by
# less than EPS_REL times the smaller of the two blocks' extents along that axis. Rough sketches are
# off by several percent of a block; 0.15 leaves room for that while a half-block offset still reads as
# an offset.
EPS_REL = 0.15

# left-of / front-of: the largest gap between neighbours, as a fraction of the smaller extent.
GAP_REL = 1.0

# near-along-x / near-along-y: a gap of at least EPS but under D_NEAR_REL times the smaller extent.
D_NEAR_REL = 0.5

# Side-by-side relations need the blocks to overlap along the other horizontal axis by at least this
# fraction of the smaller extent (ALPHA for the front view's depth, BETA for the top view's width).
ALPHA = 0.5
BETA = 0.5

# Rows, lines and grids: centre spacings are "regular" when each differs from their mean by at most
# SPACING_REL of it; blocks are "similar" when each extent is within SIMILAR_SIZE_REL of the median.
SPACING_REL = 0.15
SIMILAR_SIZE_REL = 0.15

# Grid fills: blocks' footprint area over the group's bounding rectangle.
FILL_COMPACT = 0.95  # regular-grid-compact and random-split-grid-compact
FILL_SPARSE = 0.90  # random-split-grid-sparse

# Smallest groups for the n-ary relations.
MIN_LINE = 3  # horizontal-/depth-aligned-in-a-line: two blocks are just "aligned"
MIN_GRID = 2
