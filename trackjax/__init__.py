"""trackjax: a differentiable JAX simulator for hydro-pneumatic suspensions.

Public API (DESIGN.md item 8): the names below, the public subpackages
``trackjax.metrics`` (ride metrics), ``trackjax.identify`` (calibration against measured
data) and ``trackjax.papers`` (the seed-paper reproductions), and the public modules
``trackjax.adaptive`` (diffrax adaptive and stiff reference solves; imported on demand,
so that ``import trackjax`` does not load diffrax), ``trackjax.histories`` (time
histories and per-seed metrics tables to netCDF / CSV) and ``trackjax.progress``
(progress bars). Everything else is private;
scripts, optimize/, benchmarks/ and notebooks use only these. docs/architecture.md
describes the data flow and where each kind of change goes.
"""

from trackjax._io import json_ready, read_json, write_json, write_text
from trackjax._struct import get_path, leaf_paths, params_dataclass, replace, static_field
from trackjax.batch import many, seed_mesh, shard_seeds, simulate_many, use_all_cores
from trackjax.hydraulics.realgas import compressibility
from trackjax.hydraulics.strut import (
    GAS_MODELS,
    PAPER_AS_WRITTEN,
    ConsistentStrut,
    HPSState,
    HPSUnit,
    Seed003Strut,
)
from trackjax.montecarlo import quarter_car_monte_carlo, quarter_car_road_metrics, summarize
from trackjax.presets import available_presets, load_preset
from trackjax.protocols import Model, Rig, Strut, Suspension, Unit
from trackjax.road import (
    ISO8608_GQ0,
    ROAD_DX,
    RoadInput,
    StepDependentRoadWarning,
    contact_filter_gain,
    filtered_noise_stream,
    filtered_noise_stream_profile,
    iso8608_gq0,
    iso8608_psd,
    load_profile,
    profile_filtered_noise,
    profile_spectral,
    quarter_car_road,
    repeat_profile,
    sinusoid_profile,
    triangular_obstacle_profile,
    wheel_inputs,
)
from trackjax.simulate import InputStream, Solution, best_chunk, simulate
from trackjax.stepsize import StepSizeWarning, check_step, step_report
from trackjax.vehicles.inplane import (
    INPLANE_PRESETS,
    HPSSuspension,
    InplaneModel,
    InplaneParams,
    InplaneState,
    LinearSpringDamper,
    inplane_inputs,
    inplane_preset,
)
from trackjax.vehicles.kinematics import TrailingArmParams
from trackjax.vehicles.platform import (
    PLATFORM_CONFIGS,
    AxleSet,
    PlatformModel,
    PlatformParams,
    PlatformState,
    platform_inputs,
    platform_preset,
)
from trackjax.vehicles.quarter_car import (
    QuarterCar,
    QuarterCarParams,
    QuarterCarState,
    quarter_car_preset,
)
from trackjax.vehicles.suspension import RotaryArm, SpringPack, TorsionBar, WheelDamper
from trackjax.vehicles.track import ContactParams, TrackParams

__version__ = "0.1.0"

__all__ = [
    # parameter pytrees and contracts
    "params_dataclass", "static_field", "replace", "get_path", "leaf_paths",
    "Model", "Strut", "Unit", "Suspension", "Rig",
    # I/O
    "json_ready", "write_json", "write_text", "read_json", "available_presets", "load_preset",
    "load_profile",
    # hydraulics
    "Seed003Strut", "ConsistentStrut", "HPSUnit", "HPSState", "GAS_MODELS",
    "PAPER_AS_WRITTEN", "compressibility",
    # vehicles
    "QuarterCar", "QuarterCarParams", "QuarterCarState", "quarter_car_preset",
    "InplaneModel", "InplaneParams", "InplaneState", "HPSSuspension", "LinearSpringDamper",
    "TrailingArmParams", "ContactParams", "TrackParams", "INPLANE_PRESETS",
    "inplane_inputs", "inplane_preset",
    "PlatformModel", "PlatformParams", "PlatformState", "AxleSet", "PLATFORM_CONFIGS",
    "platform_inputs", "platform_preset", "RotaryArm", "SpringPack", "TorsionBar",
    "WheelDamper",
    # roads
    "ISO8608_GQ0", "ROAD_DX", "RoadInput", "StepDependentRoadWarning", "contact_filter_gain",
    "filtered_noise_stream", "filtered_noise_stream_profile", "iso8608_gq0", "iso8608_psd",
    "profile_filtered_noise", "profile_spectral", "quarter_car_road", "repeat_profile",
    "sinusoid_profile", "triangular_obstacle_profile", "wheel_inputs",
    # time loop, batching, step size
    "InputStream", "Solution", "simulate", "best_chunk", "StepSizeWarning", "check_step",
    "step_report", "many", "seed_mesh", "shard_seeds", "simulate_many", "use_all_cores",
    # Monte Carlo
    "quarter_car_monte_carlo", "quarter_car_road_metrics", "summarize",
]
