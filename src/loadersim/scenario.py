"""Scenario files: one TOML per experiment, parsed once into frozen settings.

Unknown keys and bad values raise `ScenarioError` naming the file, the key and the allowed
choices; relative paths resolve against the scenario file. Format::

    name = "group2"
    [trajectory]      # TrajectorySettings: s1, theta_p3_deg, ...
    [constraints]     # SystemConstraints: u_min, u_max, a_min, a_max; omit for none
    [simulation]      # SimulationSettings: control_period, settle_time, model
    [controllers]     # run = ["nmpc", "pid", "smc"]; [controllers.<name>] = its settings
    [paper.<name>]    # the paper's reported maxima, printed beside ours: max_e_d, max_e_theta_deg
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from loadersim import controllers
from loadersim.constraints import SystemConstraints
from loadersim.exceptions import ControllerNotFound, LoaderSimError, ScenarioError, SettingsError
from loadersim.paths import scenarios_dir
from loadersim.trajectory import TrajectorySettings

TOP_LEVEL_KEYS = ("name", "description", "trajectory", "constraints", "simulation", "controllers", "paper")
PAPER_KEYS = ("max_e_d", "max_e_theta_deg", "where")


@dataclass(frozen=True)
class SimulationSettings:
    """How the co-simulation runs.

    Attributes:
        control_period: T, the zero-order-hold period [s] (Table 2: 0.05).
        settle_time: how long a run goes on after the tip reached position 5 [s].
        timeout: the longest a run may last [s]; a run that has not reached position 5 by then
            is incomplete. None = 2·t5 + settle_time (twice the nominal trajectory time).
        model: MJCF file of the machine; None = the bundled reference loader.
    """

    control_period: float = 0.05
    settle_time: float = 1.0
    timeout: float | None = None
    model: Path | None = None

    def __post_init__(self) -> None:
        if not self.control_period > 0:
            raise SettingsError(f"control_period must be > 0 s, got {self.control_period}")
        if not self.settle_time >= 0:
            raise SettingsError(f"settle_time must be >= 0 s, got {self.settle_time}")
        if self.timeout is not None and not self.timeout > 0:
            raise SettingsError(f"timeout must be > 0 s, got {self.timeout}")


@dataclass(frozen=True)
class Scenario:
    """One experiment: trajectory, constraints, simulation and the controllers to compare."""

    name: str
    trajectory: TrajectorySettings = TrajectorySettings()
    constraints: SystemConstraints = SystemConstraints()
    simulation: SimulationSettings = SimulationSettings()
    controllers: tuple[str, ...] = ("nmpc", "pid", "smc")
    controller_settings: Mapping[str, Any] = field(default_factory=dict)
    paper: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    description: str = ""
    source: Path | None = None

    def settings_for(self, name: str):
        """The settings object of controller `name` (defaults unless the scenario sets some)."""
        if name in self.controller_settings:
            return self.controller_settings[name]
        return controllers.controller_class(name).Settings()

    def replace(self, **changes) -> "Scenario":
        return dataclasses.replace(self, **changes)


def build_settings(cls, table: Mapping[str, Any], where: str):
    """Builds the frozen dataclass `cls` from a TOML table, strictly.

    Raises:
        ScenarioError: unknown key (lists the allowed ones), wrong type, or invalid value.
    """
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{where}: expected a table, got {type(table).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ScenarioError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(fields)}")
    values = {}
    for key, value in table.items():
        values[key] = _coerce(str(fields[key].type), value, f"{where}.{key}")
    try:
        return cls(**values)
    except (LoaderSimError, TypeError, ValueError) as exc:
        raise ScenarioError(f"{where}: {exc}") from exc


def _coerce(type_name: str, value: Any, where: str) -> Any:
    def number(v):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ScenarioError(f"{where}: expected a number, got {v!r}")
        return float(v)

    if type_name.endswith(" | None"):  # optional: TOML has no null, so a given value is set
        type_name = type_name[: -len(" | None")]
    if type_name == "float":
        return number(value)
    if type_name == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{where}: expected an integer, got {value!r}")
        return value
    if type_name == "bool":
        if not isinstance(value, bool):
            raise ScenarioError(f"{where}: expected true or false, got {value!r}")
        return value
    if type_name == "str":
        if not isinstance(value, str):
            raise ScenarioError(f"{where}: expected a string, got {value!r}")
        return value
    if type_name.startswith("tuple"):
        if not isinstance(value, list):
            raise ScenarioError(f"{where}: expected a list, got {value!r}")
        return tuple(number(v) for v in value)
    return value


def bundled_scenarios() -> list[str]:
    """Names of the scenario files shipped with loadersim."""
    return sorted(p.stem for p in scenarios_dir().glob("*.toml") if not p.stem.startswith("sweep"))


def resolve_scenario_path(path_or_name: str | Path) -> Path:
    """A scenario file by path, or by the name of a bundled one (``group2``)."""
    path = Path(path_or_name)
    if path.is_file():
        return path
    bundled = scenarios_dir() / f"{path_or_name}.toml"
    if bundled.is_file():
        return bundled
    raise ScenarioError(f"scenario {str(path_or_name)!r} not found: no such file, and the bundled "
                        f"scenarios are {', '.join(bundled_scenarios())}")


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Reads and validates a scenario file (see the module docstring for its format)."""
    path = resolve_scenario_path(path_or_name)
    try:
        table = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from exc
    return scenario_from_table(table, path)


def scenario_from_table(table: Mapping[str, Any], path: Path | None = None) -> Scenario:
    """Builds a Scenario from an already parsed TOML table (`path` for messages and paths)."""
    where = str(path) if path else "<scenario>"
    unknown = sorted(set(table) - set(TOP_LEVEL_KEYS))
    if unknown:
        raise ScenarioError(f"{where}: unknown key(s) {unknown}; allowed: {list(TOP_LEVEL_KEYS)}")
    name = table.get("name", path.stem if path else "scenario")
    if not isinstance(name, str):
        raise ScenarioError(f"{where}: name must be a string, got {name!r}")
    trajectory = build_settings(TrajectorySettings, table.get("trajectory", {}), f"{where}: [trajectory]")
    constraints = build_settings(SystemConstraints, table.get("constraints", {}), f"{where}: [constraints]")
    sim_table = dict(table.get("simulation", {}))
    if "model" in sim_table:
        model = Path(_coerce("str", sim_table["model"], f"{where}: [simulation].model"))
        if not model.is_absolute() and path is not None:
            model = (path.parent / model).resolve()
        if not model.is_file():
            raise ScenarioError(f"{where}: [simulation].model: file not found: {model}")
        sim_table["model"] = model
    simulation = build_settings(SimulationSettings, sim_table, f"{where}: [simulation]")
    ctrl_table = dict(table.get("controllers", {}))
    run = ctrl_table.pop("run", ["nmpc", "pid", "smc"])
    if not isinstance(run, list) or not run or not all(isinstance(n, str) for n in run):
        raise ScenarioError(f"{where}: [controllers].run must be a non-empty list of names")
    settings = {}
    for ctrl in [*run, *ctrl_table]:
        try:
            cls = controllers.controller_class(ctrl)
        except ControllerNotFound as exc:
            raise ScenarioError(f"{where}: [controllers]: {exc}") from exc
        if ctrl in ctrl_table:
            settings[ctrl] = build_settings(cls.Settings, ctrl_table[ctrl], f"{where}: [controllers.{ctrl}]")
    paper = {}
    for ctrl, values in table.get("paper", {}).items():
        bad = sorted(set(values) - set(PAPER_KEYS))
        if bad:
            raise ScenarioError(f"{where}: [paper.{ctrl}]: unknown key(s) {bad}; allowed: {list(PAPER_KEYS)}")
        paper[ctrl] = dict(values)
    return Scenario(name=name,
                    trajectory=trajectory, constraints=constraints, simulation=simulation,
                    controllers=tuple(run), controller_settings=settings, paper=paper,
                    description=str(table.get("description", "")), source=path)
