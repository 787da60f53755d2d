"""Two judges of whether a block structure stands: a static-equilibrium LP (fast, for search loops) and a
Drake simulation (slow, the final word), over shared contact geometry."""

from stackitup_drake.contacts import support_contacts
from stackitup_drake.stability.geometry import block_masses, validate_structure
from stackitup_drake.stability.lp import LPResult, lp_stability
from stackitup_drake.stability.sim import SimResult, SimSettings, build_scene, simulate

__all__ = [
    "LPResult",
    "SimResult",
    "SimSettings",
    "block_masses",
    "build_scene",
    "lp_stability",
    "simulate",
    "support_contacts",
    "validate_structure",
]
