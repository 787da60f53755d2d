"""Block types for sketch boxes: by outline colour, by proportions and relative size, and the global scale.

Two sources of evidence, combined per sketch:

* **Colour.** A box outlined in a library type's colour is that type. Colours are compared in CIE Lab with
  CIEDE2000, lightness down-weighted (k_L = 2) because a marker reads lighter or darker in a photo than its
  nominal colour while its hue holds. A sketch whose outlines are all washed out alike (dried-out whiteboard
  markers, a low-contrast photo) is read against its types' colours faded by one fitted s * rgb + b, where that
  explains the outlines and their shapes clearly better (see FADE_*).
* **Shape.** With one global scale s (metres per pixel), a box of w x h pixels should measure the type's
  [size[0], size[2]] (the front view shows width and height; depth is unseen). The fit minimises a robust
  (Cauchy) cost of the log-size errors over s and the types jointly: for a fixed s each box simply takes its
  cheapest type, so the joint optimum is a 1-D search over log s followed by a least-squares refinement.

A box's confidence is 1 - exp(-margin), the margin being how much the whole sketch's cost rises when that
box is forced to any other type (the scale free to move): an ambiguous sketch (a lone cube that could be
small or large) gets a low confidence, a well-determined box a confidence near 1.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import cv2
import numpy as np

from stackitup_drake.blocks import BlockLibrary
from stackitup_drake.errors import SketchError

# Log-size error that costs one unit: hand-drawn blocks are off by ~10-15 % per side.
SIGMA_LOG = 0.15
# Colour distances (CIEDE2000, k_L = 2).
# Beyond this CIEDE2000 distance from every library colour, an outline belongs to no type. Outlines read
# from the dev scans and rendered photos lie within 8.3 of their type's colour, thin filled boards in
# rendered photos up to 19; CIEDE2000 saturates for large differences (yellow vs green is only 25), so the
# bound stays below that.
COLOUR_MATCH_MAX = 22.0
# Past COLOUR_MATCH_MAX, up to COLOUR_DRIFT_MAX, an outline whose colour drifted (marker fill mixing, pencil,
# white balance) still takes its nearest type when that type is clearly nearest: the runner-up is at least
# COLOUR_CLEAR_MARGIN further. It is read with a warning; a colour farther than that from every type, or
# about as near two types, is refused.
COLOUR_DRIFT_MAX = 35.0
COLOUR_CLEAR_MARGIN = 10.0
# Colour and shape together: a labelled box whose proportions or size at the fitted scale are off its
# colour's type by more than SHAPE_CONTRADICTS (log error: a factor 1.6, three times SIGMA_LOG) is
# reconsidered. Each type then costs its shape misfit (the Cauchy cost of the fit) plus
# ((d - d_nearest) / COLOUR_SIGMA)^2 for its colour distance d; the box takes another type when that one is
# cheaper by SWITCH_MARGIN, else it keeps its colour's type with a low confidence. COLOUR_SIGMA is the
# spread of a drawn outline around its type's colour (the dev scans lie within ~8 of it).
SHAPE_CONTRADICTS = 0.47
COLOUR_SIGMA = 6.0
SWITCH_MARGIN = 2.0
DOUBTFUL_CONFIDENCE = 0.3  # at most this confidence for a box whose shape contradicts its only plausible type
NEUTRAL_CHROMA = 14.0  # an outline less colourful than this is dark ink / pencil, unless a library colour is close
NEUTRAL_MATCH_MAX = 12.0  # ... within this
LIB_NEUTRAL_CHROMA = 2 * NEUTRAL_CHROMA  # a library colour this unsaturated (navy, charcoal) may label dark ink
# Colour confidence 1 - exp(-(d2 - d1) / COLOUR_CONF_MARGIN), times exp(-max(0, d1 - COLOUR_CONF_FREE) /
# COLOUR_CONF_DECAY) (d1, d2: distance to the nearest and the second-nearest library colour): high when the
# runner-up is clearly further than the match; a match within COLOUR_CONF_FREE (the scanned outlines lie
# within ~8 of their colour) costs nothing, a farther one loses confidence slowly.
COLOUR_CONF_MARGIN, COLOUR_CONF_FREE, COLOUR_CONF_DECAY = 8.0, 10.0, 20.0
# One colour on every box reads as a coloured pen (shape mode) when the free shape fit is cheaper than that
# one type by more than this: 2 cost units, or half a unit per box for larger sketches.
PEN_COST_MARGIN, PEN_COST_PER_BOX = 2.0, 0.5
# One pen with strays (see _pen_strays): at most PEN_STRAYS_MAX boxes, and at most PEN_STRAY_SHARE of the boxes
# by count and by area, of another colour naming no type clearly, beside at least PEN_MIN_BOXES of the pen's;
# a fifth is a minority no reading of the pen's boxes should hang on (one stray among 5, two among 10).
PEN_STRAYS_MAX, PEN_STRAY_SHARE, PEN_MIN_BOXES = 2, 0.2, 4
# Scale search: a grid over log-scale in steps of a tenth of SIGMA_LOG (fine against the cost's width),
# padded by three SIGMA_LOG past the implied scales; then at most REFINE_ROUNDS IRLS rounds, until the
# log-scale moves by less than REFINE_TOL.
SCALE_STEPS_PER_SIGMA, SCALE_PAD_SIGMAS = 10, 3
REFINE_ROUNDS, REFINE_TOL = 8, 1e-6
# A drawing repeats its types: each distinct type a reading uses costs this much, so two near-identical boxes
# between two types are read as one of them together rather than one each, and a box that a type already in
# the drawing explains almost as well takes that type. Half the cost of the nearest two types the generated
# libraries allow (0.2 log apart on one side: rho(0.2 / SIGMA_LOG) = 1.02), so an exactly drawn box never
# changes type.
TYPE_USE_COST = 0.5
# The scale is ambiguous, with a warning, where another local minimum of the fit's cost over log-scale, at
# least SCALE_SEPARATION (log) away, reads some boxes as other types and costs at most SCALE_AMBIGUOUS more
# (cost units are about nats: that reading is at least a third as likely). A library of scaled copies (cubes
# of several sizes, planks 1.4 times each other) drawn with nothing else gives such sketches: no shape fit can
# tell them apart, so the reader says so.
SCALE_SEPARATION, SCALE_AMBIGUOUS = 2 * SIGMA_LOG, 1.0
# Faded outlines (a dried-out whiteboard marker, a washed-out photo): every outline of a sketch can be lighter
# and less saturated than its type's colour in the same way, each type's sRGB colour c seen as s * c + b (mixed
# with the board and squeezed by the exposure: one s and one b for the whole sketch). The fade is fitted to the
# chromatic outlines (at least FADE_MIN_BOXES, more than its two parameters) over a grid, s from FADE_S_MIN
# (a colour two-thirds washed out) to 1 and b up to FADE_B_MAX, white staying about white (s * 255 + b at most
# FADE_WHITE_MAX * 255). The faded reading replaces the colours as drawn only where its cost (the reading's shape
# and switching cost plus the Cauchy colour cost of each labelled box at its type) is lower by FADE_COST: two
# parameters fitted cost about 2 log(N) nats by BIC for N of 5-20 outlines, and 3 keeps a sketch whose colours
# already read well as drawn.
FADE_S_MIN, FADE_S_STEP = 0.3, 0.025
FADE_B_MAX, FADE_B_STEP = 180.0, 5.0
FADE_WHITE_MAX = 1.1
FADE_MIN_BOXES = 3
FADE_COST = 3.0
# ... and only where the fade explains the outlines: their median CIEDE2000 distance to their types' faded colours
# at most COLOUR_SIGMA, the spread of an outline drawn in its type's own colour (faded whiteboard sketches read
# within 2 of it; colours no type has, which a fade only brings within ~17 of some type, stay refused).
FADE_FIT_MAX = COLOUR_SIGMA


@dataclass
class TypeFit:
    """Result of assigning types: one type name and confidence per box, and the scale in metres per unit."""

    types: list[str]
    confidence: np.ndarray
    scale: float
    mode: str  # "colour", "shape", "mixed" (some boxes by colour, the rest by shape) or "given"
    cost: float = 0.0
    by_colour: np.ndarray | None = None  # which boxes got their type from their colour
    warnings: list[str] = field(default_factory=list)  # what the reader was unsure of, one line each


# ----------------------------------------------------------------------------------------------- colour


def hex_to_lab(colours: list[str]) -> np.ndarray:
    """'#rrggbb' strings -> (N, 3) CIE Lab (D65, L in 0..100)."""
    rgb = np.array([[int(c[i : i + 2], 16) for i in (1, 3, 5)] for c in colours], np.float32) / 255.0
    return cv2.cvtColor(rgb[:, None, ::-1].copy(), cv2.COLOR_BGR2Lab).reshape(-1, 3).astype(float)


def ciede2000(lab1: np.ndarray, lab2: np.ndarray, k_l: float = 2.0) -> np.ndarray:
    """CIEDE2000 colour difference, broadcast over leading axes of (..., 3) Lab arrays."""
    L1, a1, b1 = np.moveaxis(np.asarray(lab1, float), -1, 0)
    L2, a2, b2 = np.moveaxis(np.asarray(lab2, float), -1, 0)
    c_bar = (np.hypot(a1, b1) + np.hypot(a2, b2)) / 2
    g = 0.5 * (1 - np.sqrt(c_bar**7 / (c_bar**7 + 25.0**7)))
    a1p, a2p = a1 * (1 + g), a2 * (1 + g)
    c1p, c2p = np.hypot(a1p, b1), np.hypot(a2p, b2)
    h1p = np.degrees(np.arctan2(b1, a1p)) % 360
    h2p = np.degrees(np.arctan2(b2, a2p)) % 360
    dL, dC = L2 - L1, c2p - c1p
    dh = h2p - h1p
    dh = np.where(dh > 180, dh - 360, np.where(dh < -180, dh + 360, dh))
    dh = np.where(c1p * c2p == 0, 0.0, dh)
    dH = 2 * np.sqrt(c1p * c2p) * np.sin(np.radians(dh / 2))
    L_bar, c_barp = (L1 + L2) / 2, (c1p + c2p) / 2
    hsum = h1p + h2p
    h_bar = np.where(np.abs(h1p - h2p) > 180, (hsum + 360) / 2, hsum / 2)
    h_bar = np.where(c1p * c2p == 0, hsum, h_bar)
    t = (1 - 0.17 * np.cos(np.radians(h_bar - 30)) + 0.24 * np.cos(np.radians(2 * h_bar))
         + 0.32 * np.cos(np.radians(3 * h_bar + 6)) - 0.20 * np.cos(np.radians(4 * h_bar - 63)))
    s_l = 1 + 0.015 * (L_bar - 50) ** 2 / np.sqrt(20 + (L_bar - 50) ** 2)
    s_c = 1 + 0.045 * c_barp
    s_h = 1 + 0.015 * c_barp * t
    r_t = (-2 * np.sqrt(c_barp**7 / (c_barp**7 + 25.0**7))
           * np.sin(np.radians(60 * np.exp(-(((h_bar - 275) / 25) ** 2)))))
    return np.sqrt((dL / (k_l * s_l)) ** 2 + (dC / s_c) ** 2 + (dH / s_h) ** 2 + r_t * (dC / s_c) * (dH / s_h))


def colour_distances(colours_lab: np.ndarray, library: BlockLibrary) -> np.ndarray:
    """(N, T) CIEDE2000 distances from box outline colours to the library's type colours."""
    lib = hex_to_lab([t.color for t in library])
    return ciede2000(np.asarray(colours_lab, float)[:, None, :], lib[None, :, :])


def lab_hex(lab: np.ndarray) -> str:
    bgr = cv2.cvtColor(np.asarray(lab, np.float32).reshape(1, 1, 3), cv2.COLOR_Lab2BGR).reshape(3)
    r, g, b = (int(round(float(np.clip(v, 0, 1)) * 255)) for v in bgr[::-1])
    return f"#{r:02x}{g:02x}{b:02x}"


# ----------------------------------------------------------------------------------------------- shape fit


def _front_sizes(library: BlockLibrary) -> np.ndarray:
    """(T, 2) log of each type's front-view [width, height] in metres."""
    s = library.sizes()
    return np.log(s[:, [0, 2]])


def size_errors(sizes: np.ndarray, library: BlockLibrary, scale: float) -> np.ndarray:
    """(N, T) largest absolute log-size error (width or height) of each box as each type at ``scale``."""
    log_wh = np.log(np.asarray(sizes, float).reshape(-1, 2) * scale)
    return np.abs(log_wh[:, None, :] - _front_sizes(library)[None, :, :]).max(axis=2)


def _rho(z: np.ndarray) -> np.ndarray:
    """Cauchy loss: quadratic for small errors, logarithmic for outliers (a badly drawn box)."""
    return np.log1p(z * z)


def _pair_costs(log_wh: np.ndarray, log_type: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(G, N, T) cost of box n as type t at log-scales u (G,)."""
    r = log_wh[None, :, None, :] + u[:, None, None, None] - log_type[None, None, :, :]
    return _rho(r / SIGMA_LOG).sum(axis=-1)


def fit_types(
    sizes: np.ndarray,
    library: BlockLibrary,
    known: list[str | None] | None = None,
    scale_prior: tuple[float, float] | None = None,
) -> TypeFit:
    """Jointly fit one scale (metres per unit of ``sizes``) and a type per box.

    ``sizes``: (N, 2) box [width, height] in any unit (pixels). ``known``: a type name for boxes whose
    type is given (by colour or by the user), None where it is to be inferred. ``scale_prior``: optional
    (scale, sigma of log scale) when the unit is known to be roughly metric.
    """
    sizes = np.asarray(sizes, float).reshape(-1, 2)
    n = len(sizes)
    if n == 0:
        raise SketchError("no boxes to assign types to")
    if not np.all(np.isfinite(sizes)) or np.any(sizes <= 0):
        raise SketchError("box sizes must be positive")
    names = library.names
    known = list(known) if known is not None else [None] * n
    kidx = np.array([names.index(k) if k is not None else -1 for k in known])
    free = kidx < 0
    log_wh = np.log(sizes)
    log_t = _front_sizes(library)

    # Search grid over log-scale: every box/type pairing's implied scale, padded, at a fine step.
    implied = (log_t[None, :, :] - log_wh[:, None, :]).ravel()
    if scale_prior is not None:
        implied = np.append(implied, np.log(scale_prior[0]))
    step = SIGMA_LOG / SCALE_STEPS_PER_SIGMA
    u = np.arange(implied.min() - SCALE_PAD_SIGMAS * SIGMA_LOG, implied.max() + SCALE_PAD_SIGMAS * SIGMA_LOG + step,
                  step)
    cost = _pair_costs(log_wh, log_t, u)  # (G, N, T)
    fixed = np.zeros(len(u))
    if (~free).any():
        fixed = cost[:, ~free, :][:, np.arange((~free).sum()), kidx[~free]].sum(axis=1)
    prior = np.zeros(len(u))
    if scale_prior is not None:
        prior = ((u - np.log(scale_prior[0])) / scale_prior[1]) ** 2
    best_free = cost[:, free, :].min(axis=2) if free.any() else np.zeros((len(u), 0))
    total = fixed + prior + best_free.sum(axis=1)
    g = int(np.argmin(total))

    # Refine: alternate type choice and the robust (IRLS) least-squares scale.
    uu = float(u[g])
    for _ in range(REFINE_ROUNDS):
        c = _pair_costs(log_wh, log_t, np.array([uu]))[0]
        t_idx = _choose(c, free, kidx)
        r = log_t[t_idx] - log_wh  # u that would fit each dimension exactly
        w = 1.0 / (1.0 + ((uu - r) / SIGMA_LOG) ** 2)
        num, den = float((w * r).sum()), float(w.sum())
        if scale_prior is not None:
            wp = (SIGMA_LOG / scale_prior[1]) ** 2
            num, den = num + wp * np.log(scale_prior[0]), den + wp
        new = num / den
        if abs(new - uu) < REFINE_TOL:
            break
        uu = new
    c = _pair_costs(log_wh, log_t, np.array([uu]))[0]
    t0 = np.where(free, c.argmin(axis=1), kidx)  # each box's own best type at the fitted scale
    t_idx = _choose(c, free, kidx)
    pc = float(((uu - np.log(scale_prior[0])) / scale_prior[1]) ** 2) if scale_prior is not None else 0.0
    best_cost = float(c[np.arange(n), t_idx].sum()) + pc
    best_own = min(float(c[np.arange(n), t0].sum()) + pc, float(total[g]))

    conf = np.ones(n)
    if free.any() and len(names) > 1:
        # Margin: the cheapest whole-sketch cost with box i forced off its own best type (scale free); for a
        # box that took a type the drawing already uses (TYPE_USE_COST), how near that was to not paying.
        fi = np.flatnonzero(free)
        alt = cost[:, fi, :].copy()
        alt[:, np.arange(len(fi)), t0[fi]] = np.inf
        alt_best = alt.min(axis=2)  # (G, F)
        forced = total[:, None] - best_free + alt_best
        margin = np.maximum(0.0, forced.min(axis=0) - best_own)
        moved = t_idx[fi] != t0[fi]
        extra = c[fi, t_idx[fi]] - c[fi, t0[fi]]  # what the shared type costs the box over its own
        margin = np.where(moved, np.maximum(0.0, TYPE_USE_COST - extra), margin)
        conf[fi] = 1.0 - np.exp(-margin)
    mode = "given" if not free.any() else "shape"
    warnings = _scale_warning(u, total, cost, free, t_idx, uu, best_own, names)
    return TypeFit([names[i] for i in t_idx], conf, float(np.exp(uu)), mode, best_cost, ~free, warnings)


def _scale_warning(u, total, cost, free, t_idx, uu, best_own, names) -> list[str]:
    """A warning where a clearly different scale reads the free boxes about as well (SCALE_AMBIGUOUS)."""
    if not free.any() or len(u) < 3:
        return []
    inner = (total[1:-1] <= total[:-2]) & (total[1:-1] <= total[2:])
    minima = np.flatnonzero(inner) + 1
    minima = [m for m in minima if abs(u[m] - uu) >= SCALE_SEPARATION and total[m] - best_own <= SCALE_AMBIGUOUS]
    for m in sorted(minima, key=lambda m: total[m]):
        alt = cost[m].argmin(axis=1)
        changed = np.flatnonzero(free & (alt != t_idx))
        if not len(changed):
            continue
        pairs = Counter((names[t_idx[i]], names[alt[i]]) for i in changed)
        what = ", ".join(f"{k} x {a} -> {b}" if k > 1 else f"{a} -> {b}" for (a, b), k in sorted(pairs.items()))
        ratio = float(np.exp(u[m] - uu))
        size = f"{ratio:.2g} times larger" if ratio > 1 else f"{1 / ratio:.2g} times smaller"
        return [f"the blocks' sizes fit two scales about as well: read {size}, these blocks would be other "
                f"types ({what}); kept at the better fit with low "
                f"confidence (a block of another shape, or one drawn in its type's colour, would settle it)"]
    return []


def _choose(c: np.ndarray, free: np.ndarray, kidx: np.ndarray) -> np.ndarray:
    """Types at one scale from the (N, T) costs ``c``: each free box its cheapest, then, while it lowers the
    cost plus TYPE_USE_COST per distinct type, a type used only by free boxes is dropped and its boxes take
    their cheapest of the types still used. Known boxes keep ``kidx``."""
    t = np.where(free, c.argmin(axis=1), kidx)
    rows = np.arange(len(t))
    keep_used = set(kidx[~free].tolist())

    def total(tt):
        return float(c[rows, tt].sum()) + TYPE_USE_COST * len(set(tt.tolist()))

    best = total(t)
    while True:
        used = sorted(set(t.tolist()))
        trial = None
        for drop in used:
            if drop in keep_used or len(used) < 2:
                continue
            others = [k for k in used if k != drop]
            cand = t.copy()
            sel = t == drop
            cand[sel] = np.asarray(others)[c[sel][:, others].argmin(axis=1)]
            cost = total(cand)
            if cost < best - 1e-9 and (trial is None or cost < trial[0]):
                trial = (cost, cand)
        if trial is None:
            return t
        best, t = trial


# ----------------------------------------------------------------------------------------------- both


def assign_types(
    sizes: np.ndarray,
    colours_lab: np.ndarray | None,
    library: BlockLibrary,
    where: str = "sketch",
    box_names: list[str] | None = None,
) -> TypeFit:
    """Types for raster boxes: by colour where the outline is coloured, by shape where it is dark ink.

    The mode is decided per sketch: a box is colour-labelled when its outline is chromatic or close to a
    library colour (a library may hold a dark colour such as navy); every other box is inferred from its
    shape with the scale fitted to all boxes. A drifted outline colour takes its nearest type when that
    type is clearly nearest (with a warning); a chromatic outline far from every library colour, or about
    as near two of them, is an error. A labelled box whose shape contradicts its colour's type takes the
    type that explains colour and shape best, or keeps its colour's type with a low confidence and a
    warning. A sketch whose outlines are all about one colour, but for a few strays (see _pen_strays), is
    read as drawn with one pen (shape mode, with a warning) unless that colour, as the label of the boxes
    near a type's colour, fits their shapes about as well as the free shape fit (PEN_COST_MARGIN).
    """
    sizes = np.asarray(sizes, float).reshape(-1, 2)
    n = len(sizes)
    box_names = box_names or [f"box {i}" for i in range(n)]
    if colours_lab is None:
        return fit_types(sizes, library)
    colours_lab = np.asarray(colours_lab, float).reshape(-1, 3)
    d = colour_distances(colours_lab, library)  # (N, T)
    chroma = np.hypot(colours_lab[:, 1], colours_lab[:, 2])
    lib_lab = hex_to_lab([t.color for t in library])
    order = np.argsort(d, axis=1)
    best = order[:, 0]
    dbest = d[np.arange(n), best]
    neutral = chroma < NEUTRAL_CHROMA
    # A neutral (grey/black) outline is labelled only by a close library colour that is itself near-neutral.
    lib_neutral = np.hypot(lib_lab[:, 1], lib_lab[:, 2]) < LIB_NEUTRAL_CHROMA
    labelled = np.where(neutral, (dbest <= NEUTRAL_MATCH_MAX) & lib_neutral[best], True)
    d2 = d[np.arange(n), order[:, 1]] if len(library) > 1 else np.full(n, np.inf)
    if not labelled.any():
        return fit_types(sizes, library)
    # Outlines whose colour clearly names a type: a match, with the runner-up clearly further.
    clear = labelled & (dbest <= COLOUR_MATCH_MAX) & (d2 - dbest >= COLOUR_CLEAR_MARGIN)
    strays = _pen_strays(colours_lab, sizes, clear)
    if n >= 2 and strays is not None and len(set(best[clear & ~strays])) <= 1:
        # Every outline in about one colour, clearly naming at most one type (outlines that clearly name two
        # types are labels): a pen (dark ink with a tint, a blue ballpoint, a whiteboard marker), unless
        # that colour, as the label of the boxes it clearly names, explains their shapes about as well as
        # the free shape fit (a sketch of one type drawn in its colour). A pen colour that names no type
        # clearly carries no type. A few strays in other colours (see _pen_strays) leave a pen a pen; a stray
        # that labels a type by a drifted colour keeps that label where the colour reading is as cheap.
        free = fit_types(sizes, library)
        if clear.any() or (strays & labelled).any():
            try:
                if strays.any():  # not quite one colour: the colour reading as any other, a fade included
                    coloured, colour_cost = _read_faded(sizes, colours_lab, d, neutral, labelled, library, where,
                                                        box_names)
                else:
                    coloured, colour_cost = _read_colours(sizes, colours_lab, d, order, dbest, d2, neutral,
                                                          labelled, library, where, box_names)
                if colour_cost - free.cost <= max(PEN_COST_MARGIN, PEN_COST_PER_BOX * n):
                    return coloured
            except SketchError:
                pass  # an outline off every type's colour: the pen reading below
        pen = lab_hex(np.median(colours_lab[~strays], axis=0))
        near = [library.names[i] for i in np.unique(best[clear & ~strays])]
        if near:
            pen_warning = (f"every block is drawn in one pen, {pen}, the colour of {near[0]}, but the blocks' "
                           "shapes do not fit that type: types read from the blocks' shapes")
        else:
            pen_warning = (f"every block is drawn in {pen}, the colour of no block type: types read from the "
                           "blocks' shapes")
        if strays.any():
            pen_warning = pen_warning.replace("every block is", f"every block but {int(strays.sum())} is", 1)
            pen_warning += ("; " + ", ".join(box_names[i] for i in np.flatnonzero(strays))
                            + " in another colour naming no type clearly (a stray mark, a ruled line?) read the same way")
        free.warnings = [pen_warning, *free.warnings]
        return free
    return _read_faded(sizes, colours_lab, d, neutral, labelled, library, where, box_names)[0]


def _read_faded(sizes, colours_lab, d, neutral, labelled, library, where, box_names):
    """The colour reading, as drawn or with the sketch's outline colours faded (see FADE_*): the faded reading
    is taken when it explains colours and shapes together clearly better (by FADE_COST) than the colours as
    drawn, or reads a sketch the colours as drawn refuse; it says so in a warning. Returns the TypeFit and its
    shape and switching cost (as _read_colours)."""
    n = len(sizes)

    def reading(dd):
        order = np.argsort(dd, axis=1)
        db = dd[np.arange(n), order[:, 0]]
        dd2 = dd[np.arange(n), order[:, 1]] if len(library) > 1 else np.full(n, np.inf)
        fit, cost = _read_colours(sizes, colours_lab, dd, order, db, dd2, neutral, labelled, library, where,
                                  box_names)
        chosen = np.array([library.names.index(t) for t in fit.types])
        at_type = dd[np.arange(n), chosen][labelled]
        return fit, cost + float(_rho(at_type / COLOUR_SIGMA).sum()), float(np.median(at_type)), cost

    try:
        plain, plain_cost, _, plain_shape = reading(d)
        refusal = None
    except SketchError as exc:
        plain, plain_cost, refusal = None, np.inf, exc
    fade = _fit_fade(colours_lab[labelled & ~neutral], library)
    if fade is not None:
        s, b, d_faded = fade[0], fade[1], colour_distances_faded(colours_lab, library, *fade)
        try:
            faded, faded_cost, faded_median, faded_shape = reading(d_faded)
        except SketchError:
            faded = None
        if (faded is not None and faded_median <= FADE_FIT_MAX and faded_cost + FADE_COST < plain_cost
                and faded.types != (plain.types if plain else None)):
            faded.warnings = [f"the outline colours look faded (each type's colour as if {100 * (1 - s):.0f} % "
                              f"washed towards grey {min(255, b / max(1e-6, 1 - s)):.0f}: a dried-out marker, a "
                              "low-contrast photo); types read against the faded colours", *faded.warnings]
            return faded, faded_shape
    if refusal is not None:
        raise refusal
    return plain, plain_shape


def _faded_library(library: BlockLibrary, s: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., T, 3) Lab of the library's colours faded to s * rgb + b (sRGB 0..255, s and b broadcast)."""
    rgb = np.array([[int(t.color[i : i + 2], 16) for i in (1, 3, 5)] for t in library], np.float32)
    s, b = np.asarray(s, np.float32), np.asarray(b, np.float32)
    out = np.clip(s[..., None, None] * rgb + b[..., None, None], 0.0, 255.0) / 255.0
    shape = out.shape
    lab = cv2.cvtColor(out.reshape(1, -1, 3)[:, :, ::-1].copy(), cv2.COLOR_BGR2Lab)
    return lab.reshape(shape).astype(float)


def colour_distances_faded(colours_lab: np.ndarray, library: BlockLibrary, s: float, b: float) -> np.ndarray:
    """(N, T) CIEDE2000 distances from outline colours to the library's colours faded by (s, b)."""
    lib = _faded_library(library, np.array(s), np.array(b))
    return ciede2000(np.asarray(colours_lab, float)[:, None, :], lib[None, :, :])


def _fit_fade(colours_lab: np.ndarray, library: BlockLibrary) -> tuple[float, float] | None:
    """The fade (s, b) over the FADE_* grid that brings the chromatic outlines nearest their nearest types
    (Cauchy cost of the CIEDE2000 distance, COLOUR_SIGMA), or None: too few outlines, or no fade better than
    none."""
    if len(colours_lab) < FADE_MIN_BOXES:
        return None
    s, b = np.meshgrid(np.arange(FADE_S_MIN, 1.0 + 1e-9, FADE_S_STEP), np.arange(0.0, FADE_B_MAX + 1e-9,
                                                                                  FADE_B_STEP), indexing="ij")
    ok = s * 255.0 + b <= 255.0 * FADE_WHITE_MAX
    s, b = s[ok], b[ok]
    lib = _faded_library(library, s, b)  # (G, T, 3)
    dist = ciede2000(np.asarray(colours_lab, float)[None, :, None, :], lib[:, None, :, :])  # (G, N, T)
    cost = _rho(dist.min(axis=2) / COLOUR_SIGMA).sum(axis=1)
    g = int(np.argmin(cost))
    if s[g] == 1.0 and b[g] == 0.0:
        return None
    return float(s[g]), float(b[g])


def _read_colours(sizes, colours_lab, d, order, dbest, d2, neutral, labelled, library, where, box_names):
    """The colour reading of assign_types: labelled boxes take their colour's type (a drifted colour its
    clearly nearest, a shape that contradicts the colour the type explaining both), the others their shape's.
    Returns the TypeFit and what that reading costs: its shape cost plus the colour cost of each box read
    as a type other than its colour's (as _colour_and_shape weighs them)."""
    n = len(sizes)
    best = order[:, 0]
    warnings = []
    for i in np.flatnonzero(labelled & ~neutral & (dbest > COLOUR_MATCH_MAX)):
        near = library.names[best[i]]
        if dbest[i] <= COLOUR_DRIFT_MAX and d2[i] - dbest[i] >= COLOUR_CLEAR_MARGIN:
            warnings.append(f"{box_names[i]} is outlined in {lab_hex(colours_lab[i])}, off every type's colour; "
                            f"read as the nearest, {near} {library[near].color} (colour difference {dbest[i]:.0f})")
            continue
        runner_up = f", then {library.names[order[i, 1]]} at {d2[i]:.0f}" if len(library) > 1 else ""
        raise SketchError(
            f"{where}: {box_names[i]} is outlined in {lab_hex(colours_lab[i])}, which is not the colour of any "
            f"block type (nearest: {near} {library[near].color}, colour difference {dbest[i]:.0f}{runner_up}); "
            "draw it in a type's colour or in dark ink"
        )
    known = [library.names[best[i]] if labelled[i] else None for i in range(n)]
    fit = fit_types(sizes, library, known)
    switched, doubtful, shape_warnings = _colour_and_shape(sizes, d, dbest, labelled, known, fit.scale, library,
                                                           box_names)
    warnings += shape_warnings
    if switched:
        known = [switched[i][0] if i in switched else k for i, k in enumerate(known)]
        fit = fit_types(sizes, library, known)
    # Colour confidence: the margin to the nearest other library colour, discounted for a distant match.
    cc = np.exp(-np.maximum(0.0, dbest - COLOUR_CONF_FREE) / COLOUR_CONF_DECAY)
    if len(library) > 1:  # the colour confidence of the type each box now has
        chosen = np.array([library.names.index(t) for t in fit.types])
        d_chosen = d[np.arange(n), chosen]
        d_other = np.where(chosen == order[:, 0], d2, dbest)
        cc = ((1.0 - np.exp(-np.maximum(0.0, d_other - d_chosen) / COLOUR_CONF_MARGIN))
              * np.exp(-np.maximum(0.0, d_chosen - COLOUR_CONF_FREE) / COLOUR_CONF_DECAY))
    conf = np.where(labelled, np.clip(cc, 0.0, 1.0), fit.confidence)
    conf = np.where(doubtful, np.minimum(conf, DOUBTFUL_CONFIDENCE), conf)
    for i, (_, margin) in switched.items():
        conf[i] = 1.0 - np.exp(-margin / (2 * SWITCH_MARGIN))
    mode = "colour" if labelled.all() else "mixed"
    colour_cost = sum(((d[i, library.names.index(t)] - dbest[i]) / COLOUR_SIGMA) ** 2
                      for i, (t, _) in switched.items())
    return (TypeFit(fit.types, conf, fit.scale, mode, fit.cost, labelled, warnings + fit.warnings),
            fit.cost + colour_cost)


def _pen_strays(colours_lab: np.ndarray, sizes: np.ndarray, clear: np.ndarray) -> np.ndarray | None:
    """Whether the outlines are one pen but for a few strays: None if not, else which boxes are the strays.

    The pen is the outlines within COLOUR_MATCH_MAX of the median colour (all of them: one pen).
    Outlines off that colour are strays (a pale box closed by ruled lines, a mark in another pen) when they
    are a small minority both by count and by area (PEN_STRAY_SHARE, at most PEN_STRAYS_MAX), the pen draws
    at least PEN_MIN_BOXES, and no stray's colour clearly names a type (a box drawn in a type's colour among
    ink boxes is a label: a mixed sketch)."""
    colours_lab = np.asarray(colours_lab, float)
    off = ciede2000(colours_lab, np.median(colours_lab, axis=0)[None]) > COLOUR_MATCH_MAX
    if not off.any():
        return off
    area = np.prod(np.asarray(sizes, float), axis=1)
    if (off.sum() > min(PEN_STRAYS_MAX, PEN_STRAY_SHARE * len(off)) or (~off).sum() < PEN_MIN_BOXES
            or area[off].sum() > PEN_STRAY_SHARE * area.sum() or (clear & off).any()):
        return None
    return off


def _colour_and_shape(sizes, d, dbest, labelled, known, scale, library, box_names):
    """Labelled boxes whose shape contradicts their colour's type (see SHAPE_CONTRADICTS): the type that
    explains colour and shape best. Returns {box: (new type, its cost margin)} for the boxes that change
    type, which boxes stay doubtful, and a warning for each box reconsidered."""
    names = library.names
    log_wh, log_t = np.log(sizes), _front_sizes(library)
    u = np.array([np.log(scale)])
    errors = size_errors(sizes, library, scale)  # (N, T)
    shape_cost = _pair_costs(log_wh, log_t, u)[0]  # (N, T)
    colour_cost = np.where(d <= COLOUR_DRIFT_MAX, ((d - dbest[:, None]) / COLOUR_SIGMA) ** 2, np.inf)
    total = shape_cost + colour_cost
    switched, doubtful, warnings = {}, np.zeros(len(sizes), bool), []
    for i in np.flatnonzero(labelled):
        t = names.index(known[i])
        if errors[i, t] <= SHAPE_CONTRADICTS:
            continue
        w_h = f"{sizes[i, 0] / sizes[i, 1]:.2g}:1"
        t_wh = f"{library[known[i]].size[0] / library[known[i]].size[2]:.2g}:1"
        alt = int(np.argmin(total[i]))
        if alt != t and total[i, t] - total[i, alt] >= SWITCH_MARGIN and errors[i, alt] <= SHAPE_CONTRADICTS:
            warnings.append(f"{box_names[i]} has the colour of {known[i]} ({t_wh}) but is drawn {w_h}: read as "
                            f"{names[alt]}, which explains its colour and shape best")
            runner_up = np.partition(total[i], 1)[1]
            switched[int(i)] = (names[alt], float(runner_up - total[i, alt]))
        else:
            doubtful[i] = True
            warnings.append(f"{box_names[i]} has the colour of {known[i]} but its size and proportions ({w_h}, "
                            f"the type {t_wh}) do not fit it; kept as {known[i]} with low confidence")
    return switched, doubtful, warnings
