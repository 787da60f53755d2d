"""The pipeline as a Drake Diagram of LeafSystems (see builder.py for the systems and their ports)."""

from stackitup_drake.systems.builder import Pipeline, PipelineOptions, PipelineResult, build_pipeline
from stackitup_drake.design.loop import GroundingRequest, LoopState, Verdict
from stackitup_drake.systems.design import (
    STAGE_PERIOD,
    DiffusionGrounding,
    HiddenSupportUpdate,
    SketchToGraph,
    StabilityEvaluator,
    StructureFinisher,
)

__all__ = [
    "STAGE_PERIOD", "DiffusionGrounding", "GroundingRequest", "HiddenSupportUpdate", "LoopState", "Pipeline",
    "PipelineOptions", "PipelineResult", "SketchToGraph", "StabilityEvaluator", "StructureFinisher", "Verdict",
    "build_pipeline",
]
