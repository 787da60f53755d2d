"""The plan for a real robot: goal and start poses of each block as 4x4 matrices (the paper's appendix:
identity orientation, the block centre as translation), the grasp (TCP in the block frame) and the TCP key
poses, their IK joint positions, and the joint trajectory (plan.json, and plan_trajectory.csv sampled
every EXPORT_DT seconds). Frames: world = structure frame (table top z = 0); the TCP is fr3_hand_tcp.
"""

from __future__ import annotations

import io

import numpy as np
from pydrake.math import RigidTransform

from stackitup_drake.robot import fr3_model as fr3
from stackitup_drake.robot.planner import Plan
from stackitup_drake.robot.scenario import Scenario
from stackitup_drake.robot.timeline import Timeline

EXPORT_DT = 0.01


def _matrix(X: RigidTransform) -> list[list[float]]:
    return np.round(X.GetAsMatrix4(), 6).tolist()


def plan_to_dict(plan: Plan, scenario: Scenario, timeline: Timeline) -> dict:
    return {
        "robot": "Franka Research 3 + Franka Hand",
        "world_frame": "structure frame: table top z = 0, x right, y away from the viewer, z up (metres)",
        "tcp_frame": fr3.TCP_FRAME,
        "joint_names": list(fr3.ARM_JOINT_NAMES),
        "base_translation": np.round(scenario.base_translation(), 6).tolist(),
        "order": plan.order,
        "planning_time_s": round(plan.planning_seconds, 3),
        "blocks": [
            {
                "id": bp.id,
                "type": plan.structure.blocks[bp.index].type,
                "size": [round(float(v), 6) for v in plan.structure.blocks[bp.index].size],
                "goal_pose": _matrix(RigidTransform(bp.goal)),
                "initial_pose": _matrix(RigidTransform(bp.supply)),
                "grasp_pose": _matrix(bp.grasp.X_BT()),
                "grasp_axis": "xy"[bp.grasp.axis],
                "finger_opening_m": round(bp.grasp.opening, 4),
                "tcp_poses": {name: _matrix(X) for name, X in bp.poses.items()},
                "joint_positions": {name: np.round(q[:7], 6).tolist() for name, q in bp.q.items()},
                "planning_time_s": round(bp.planning_seconds, 3),
            }
            for bp in plan.blocks
        ],
        "phases": [
            {"name": p.name, "block": p.block_id, "t_start": round(p.t0, 4), "t_end": round(p.t1, 4)}
            for p in timeline.phases
        ],
        "trajectory": {
            "file": "plan_trajectory.csv",
            "dt": EXPORT_DT,
            "columns": ["t"] + [f"q{i}" for i in range(1, 8)] + [f"qd{i}" for i in range(1, 8)] + ["finger"],
        },
    }


def trajectory_csv(timeline: Timeline) -> str:
    """t, 7 joint positions (rad), 7 joint velocities (rad/s), each finger's position command (m)."""
    out = io.StringIO()
    out.write("t," + ",".join(f"q{i}" for i in range(1, 8)) + "," + ",".join(f"qd{i}" for i in range(1, 8)))
    out.write(",finger\n")
    arm_v = timeline.arm.derivative(1)
    for t in np.arange(0.0, timeline.duration + 1e-9, EXPORT_DT):
        q = timeline.arm.value(t).ravel()
        v = arm_v.value(t).ravel()
        f = timeline.finger.value(t).ravel()[0]
        out.write(f"{t:.3f}," + ",".join(f"{x:.6f}" for x in q) + "," + ",".join(f"{x:.6f}" for x in v))
        out.write(f",{f:.5f}\n")
    return out.getvalue()
