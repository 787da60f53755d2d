"""Pictures of the robot building a planned structure: the execution Diagram (robot.execute.BuildRun, as
`execute` runs it) with a VTK renderer added to the station's SceneGraph, simulated again and photographed
at chosen moments.

    images = build_snapshots(plan, scenario, library)      # after each block is released, and at the end
    write_strip("build.png", images)

The re-simulation is the same deterministic run as `execute`'s (same plan, same Diagram, same steps).
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import (
    ClippingRange,
    ColorRenderCamera,
    MakeRenderEngineVtk,
    RenderCameraCore,
    RenderEngineVtkParams,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.sensors import CameraInfo

from stackitup_drake.blocks import BlockLibrary
from stackitup_drake.robot.planner import Plan
from stackitup_drake.robot.scenario import Scenario
from stackitup_drake.robot.execute import BuildRun
from stackitup_drake.robot.timeline import build_timeline
from stackitup_drake.viz.images import rgb_to_bgr

EYE = (0.7, -0.85, 0.7)  # m: in front of the build site, to the right, above (the viewer looks along +y)
TARGET = (0.0, 0.18, 0.2)


def camera_pose(eye=EYE, target=TARGET) -> RigidTransform:
    """A camera at ``eye`` looking at ``target``, the world's z up in the picture."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    return RigidTransform(RotationMatrix(np.column_stack([x, np.cross(z, x), z])), eye)


def release_times(plan: Plan, scenario: Scenario) -> list[tuple[str, float]]:
    """(caption, time): the end of each block's release, and the end of the build."""
    timeline = build_timeline(plan, scenario.hand_controller)
    moments = [(f"block {p.block_id} placed", p.t1) for p in timeline.phases if p.name == "release"]
    return moments + [("built", timeline.duration)]


def build_snapshots(plan: Plan, scenario: Scenario, library: BlockLibrary | None,
                    moments: list[tuple[str, float]] | None = None, width: int = 640, height: int = 480,
                    X_WC: RigidTransform | None = None) -> list[tuple[str, np.ndarray]]:
    """(caption, BGR image) at each moment (default: :func:`release_times`)."""
    camera = ColorRenderCamera(
        RenderCameraCore("snapshots", CameraInfo(width, height, np.pi / 4), ClippingRange(0.05, 10.0), RigidTransform()),
        False)
    run = BuildRun(plan, scenario, library, prepare=lambda station: station.scene_graph.AddRenderer(
        "snapshots", MakeRenderEngineVtk(RenderEngineVtkParams())))
    scene_graph = run.station.scene_graph
    X_WC = X_WC or camera_pose()
    images = []
    for caption, t in moments or release_times(plan, scenario):
        run.advance_to(t)
        query = run.diagram.GetOutputPort("query_object").Eval(run.root)
        image = query.RenderColorImage(camera, scene_graph.world_frame_id(), X_WC)
        images.append((caption, rgb_to_bgr(image.data)))
    return images


def strip(images: list[tuple[str, np.ndarray]], columns: int = 4) -> np.ndarray:
    """The images side by side (``columns`` per row), each captioned."""
    import cv2

    h, w = images[0][1].shape[:2]
    rows = -(-len(images) // columns)
    out = np.full((rows * h, min(columns, len(images)) * w, 3), 255, np.uint8)
    for k, (caption, img) in enumerate(images):
        tile = np.ascontiguousarray(img)
        cv2.putText(tile, caption, (12, 32), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (20, 20, 20), 2, cv2.LINE_AA)
        r, c = divmod(k, columns)
        out[r * h:(r + 1) * h, c * w:(c + 1) * w] = tile
    return out
