"""The Meshcat replay of a standing test (``view3d.html``), drawn from the poses the test itself sampled.

The verdict's simulation (stability/sim.py) samples every block's pose every ``check_interval`` (50 ms) to
judge its farthest excursion, and keeps them in ``SimResult.trace``. The replay shows those poses in the
scene the test ran in (the same table and blocks, MeshcatVisualizer's drawing), one keyframe per sample,
so it needs no second simulation. A verdict without samples is simulated again for its replay, with its own
settings.
"""

from __future__ import annotations

from pathlib import Path

from stackitup_drake.blocks import BlockLibrary, Structure


def look_at_structure(meshcat, structure: Structure) -> None:
    """Point Meshcat's camera at the structure from the front, a little from the right and above, at a
    distance that shows all of it (the default camera, metres away, shows centimetre blocks as a dot)."""
    import numpy as np

    if not structure.blocks:
        return
    lo, hi = structure.lo_hi()
    lo, hi = lo.min(axis=0), hi.max(axis=0)
    target = (lo + hi) / 2
    reach = max(float(np.max(hi - lo)), 0.05)
    meshcat.SetCameraPose(target + reach * np.array([0.7, -1.5, 0.7]), target)


def replay_html(structure: Structure, library: BlockLibrary | None, sim, path: str | Path) -> None:
    """Write a self-contained Meshcat replay of ``sim`` (a stability.sim.SimResult of ``structure``) to
    ``path``."""
    from pydrake.geometry import Meshcat
    from pydrake.math import RigidTransform, RotationMatrix

    from stackitup_drake.stability.sim import build_scene, simulate

    if not sim.trace or len(sim.trace[0][1]) != len(structure):
        simulate(structure, library, sim.settings, html=path, validate=False)
        return
    meshcat = Meshcat()
    scene = build_scene(structure, library, sim.settings, meshcat)
    look_at_structure(meshcat, structure)
    context = scene.diagram.CreateDefaultContext()
    plant_context = scene.plant.GetMyMutableContextFromRoot(context)
    meshcat.StartRecording(frames_per_second=1.0 / sim.settings.check_interval,
                           set_visualizations_while_recording=False)
    for t, positions, rotations in sim.trace:
        context.SetTime(t)
        for body, p_WB, R_WB in zip(scene.bodies, positions, rotations):
            scene.plant.SetFreeBodyPose(plant_context, body, RigidTransform(RotationMatrix(R_WB), p_WB))
        scene.diagram.ForcedPublish(context)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    Path(path).write_text(meshcat.StaticHtml(), encoding="utf-8")
