"""The build station's scenario: a YAML file with a plant configuration, model directives and the station's
own settings (build site, supply area, controller gains, finger-pad contact). See
``models/fr3/build_station.scenario.yaml``.
"""

# No `from __future__ import annotations`: yaml_load_typed reads the field types at run time.
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.parsing import ModelDirective, ModelDirectives
from pydrake.multibody.plant import MultibodyPlantConfig

from stackitup_drake.errors import StackitupError
from stackitup_drake.robot.fr3_model import FR3_MODEL_DIR

DEFAULT_SCENARIO = FR3_MODEL_DIR / "build_station.scenario.yaml"


@dataclass
class BoxRegion:
    lo: list[float] = field(default_factory=lambda: [-0.3, -0.2, 0.0])
    hi: list[float] = field(default_factory=lambda: [0.3, 0.2, 0.5])


@dataclass
class SupplyConfig:
    min_radius: float = 0.36
    max_radius: float = 0.64
    keep_out: float = 0.08
    spacing: float = 0.08
    grid: float = 0.01


@dataclass
class ArmControllerConfig:
    kp: list[float] = field(default_factory=lambda: [600.0] * 4 + [250.0, 150.0, 50.0])
    kd: list[float] = field(default_factory=lambda: [50.0] * 4 + [30.0, 25.0, 15.0])


@dataclass
class HandControllerConfig:
    kp: float = 4000.0
    kd: float = 40.0
    grasp_force: float = 20.0
    speed: float = 0.1


@dataclass
class PadContactConfig:
    friction: float = 1.0
    dissipation: float = 5.0


@dataclass
class Scenario:
    plant_config: MultibodyPlantConfig = field(default_factory=MultibodyPlantConfig)
    directives: list[ModelDirective] = field(default_factory=list)
    build_site: BoxRegion = field(default_factory=BoxRegion)
    supply: SupplyConfig = field(default_factory=SupplyConfig)
    arm_controller: ArmControllerConfig = field(default_factory=ArmControllerConfig)
    hand_controller: HandControllerConfig = field(default_factory=HandControllerConfig)
    pad_contact: PadContactConfig = field(default_factory=PadContactConfig)

    def model_directives(self) -> ModelDirectives:
        return ModelDirectives(directives=self.directives)

    def base_translation(self) -> np.ndarray:
        """Where the directives weld the FR3 base (fr3::fr3_link0) to the world."""
        for d in self.directives:
            if d.add_weld and d.add_weld.child == "fr3::fr3_link0":
                return np.array(d.add_weld.X_PC.GetDeterministicValue().translation())
        raise StackitupError("scenario: no add_weld of fr3::fr3_link0 to the world")


def load_scenario(path: "str | Path | None" = None) -> Scenario:
    """Read a scenario file (default: the shipped build station); errors name the file."""
    path = Path(path) if path is not None else DEFAULT_SCENARIO
    if not path.is_file():
        raise StackitupError(f"{path}: no such scenario file")
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path), defaults=Scenario())
    except Exception as exc:  # yaml_load_typed raises RuntimeError/KeyError/... with the offending key
        first_line = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise StackitupError(f"{path}: not a valid scenario ({first_line})") from None
    if len(scenario.arm_controller.kp) != 7 or len(scenario.arm_controller.kd) != 7:
        raise StackitupError(f"{path}: arm_controller.kp and .kd need 7 values (one per joint)")
    return scenario
