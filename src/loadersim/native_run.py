"""A whole run on the kinematic plant in C, for the controllers that have a C kernel (PID, SMC).

The loop of `simulation.run_controller`, the controller's `compute`, `Plant.step` and the record
run in `plant/native_run.c`, with the same operations as the Python, so the run has the same
numbers (tests/test_native.py); it costs about what MuJoCo's own steps cost, where the Python
loop adds a third (benchmarks/bench_step.py). The C runs `CHUNK` steps per call, so a long run's
record is written into buffers of a bounded size, and the measurement noise is drawn per chunk
from the plant's generator in the order the Python draws it.

A run goes to C only where everything in it has a C twin: the kinematic plant without a soil
model, the C measurement (`plant.native`), the compiled Φk⁻¹, a controller whose
`native_kernel` names one, no observer. Anything else, and a run the C cannot finish as the
Python would (`NATIVE_RUN_FALLBACK`: the reference leaves the workspace, a command is not
finite), runs in Python.
"""

from __future__ import annotations

import ctypes
from collections import deque
from dataclasses import dataclass

import numpy as np

from loadersim.metrics import COMPLETION_TOLERANCE
from loadersim.plant.core import STOP_NAMES
from loadersim.plant.native import MAX_KNOTS, RUN, RUN_STATE, _library, _offsets

R, X = _offsets(RUN), _offsets(RUN_STATE)
CONTROLLERS = {"pid": 1, "smc": 2}
"""The controller kernels of `native_run.c`, by the name `Controller.native_kernel` gives."""
DIAGNOSTIC = {"pid": "saturated", "smc": "sliding_norm"}
"""Each kernel's one diagnostic, as its controller names it in `Command.diagnostics`."""
CHUNK = 256
"""Control steps per call into C (12.8 s at T = 0.05 s)."""
FALLBACK, WARNED = -1, -2


@dataclass
class LoopRecord:
    """What a run's loop records (in Python or in C), one row per control step: arrays as
    `simulation.RunResult` names them, the pins' and signals' series by name, and the last
    measurement."""

    t: np.ndarray
    xi: np.ndarray
    q: np.ndarray
    u: np.ndarray
    loop: np.ndarray
    force: np.ndarray
    stops: list[tuple[str, ...]]
    xpos: np.ndarray
    xquat: np.ndarray
    pins: dict[str, np.ndarray]
    signals: dict[str, np.ndarray]
    diagnostics: dict[str, np.ndarray]
    last: object


def kernel_for(plant, controller, observer) -> tuple[str, tuple[float, ...]] | None:
    """The controller's C kernel, where this run can go to C; else None."""
    if observer is not None or plant._kernel is None or plant.drives is not None or plant.digging is not None:
        return None
    named = getattr(controller, "native_kernel", None)  # a plugin need not derive from Controller
    kernel = named() if named is not None else None
    if kernel is None or kernel[0] not in CONTROLLERS:
        return None
    inverse = controller.context.kinematics._pose_inverse
    return kernel if inverse is not None and hasattr(inverse, "_f") else None


def run(plant, controller, kernel, trajectory, steps: int, settle_steps: int, measured) -> LoopRecord | None:
    """The run from the plant's and the controller's reset state and the reading `measured` at
    t = 0, at most `steps` control steps; None where it falls back to Python (the plant and the
    controller then need a reset).

    Raises:
        SimulationError: MuJoCo warned.
    """
    library, native = _library(), plant._kernel
    m, d = plant.model, plant.data
    name, gains = kernel
    kinematics = controller.context.kinematics
    inverse = kinematics._pose_inverse
    inverse._inputs[1][:] = kinematics._pose_parameters  # C writes only ξ (arg 0)
    r = _constants(plant, controller, name, gains, trajectory, steps, settle_steps, inverse)
    x = np.zeros(X["_size"])
    x[X["reached_at"]] = -1.0
    latency = plant.settings.latency_steps
    ring = np.zeros(3 * max(latency, 1))
    reading = np.array([measured.t, *measured.xi, *measured.q], dtype=float)
    fn = (ctypes.c_void_p * 5)(ctypes.cast(inverse._f, ctypes.c_void_p).value, ctypes.addressof(inverse._args),
                               ctypes.addressof(inverse._res), inverse._iw.ctypes.data, inverse._w.ctypes.data)
    n_loads, nbody = len(native.loads), m.nbody
    chunks, rng, noisy = [], plant._rng, plant._noisy
    while not x[X["done"]]:
        rows = min(CHUNK, steps - int(x[X["step"]]))
        if rows <= 0:
            break
        drawn_from = rng.bit_generator.state
        noise = rng.normal(0.0, 1.0, (rows, 6)) * plant._noise_sigma if noisy else np.zeros((1, 6))
        buffers = [np.empty(rows), np.empty((rows, 3)), np.empty((rows, 3)), np.empty((rows, 3)), np.empty(rows),
                   np.empty((rows, 2)), np.empty((rows, 6)), np.empty((rows, n_loads)), np.empty((rows, nbody, 3)),
                   np.empty((rows, nbody, 4)), np.empty(rows)]
        record = (ctypes.c_void_p * len(buffers))(*(b.ctypes.data for b in buffers))
        done = library.loadersim_kinematic_run(
            native._pointers[0], native._pointers[1], native._pointers[2], native._snapshot.ctypes.data,
            plant._external.ctypes.data, r.ctypes.data, x.ctypes.data, fn, noise.ctypes.data, ring.ctypes.data,
            reading.ctypes.data, native.out.ctypes.data, native.loads.ctypes.data, record, rows)
        if done == WARNED:
            plant._check_warnings()  # raises, naming the warning
        if done == FALLBACK:
            return None
        if noisy and done < rows:  # the generator as the Python leaves it: one draw per step taken
            rng.bit_generator.state = drawn_from
            rng.normal(0.0, 1.0, (done, 6))
        chunks.append([b[:done] for b in buffers])
    return _record(plant, controller, name, chunks, x, ring, latency)


def _constants(plant, controller, name, gains, trajectory, steps, settle_steps, inverse) -> np.ndarray:
    r = np.zeros(R["_size"])
    n = len(trajectory.arc)
    if n > MAX_KNOTS:
        raise ValueError(f"a path of {n} knots; the C run takes {MAX_KNOTS}")
    r[R["n_arc"]] = n
    r[R["arc"]:R["arc"] + n] = trajectory._arc_list
    r[R["knots"]:R["knots"] + 3 * n] = np.ravel(trajectory._knots)
    r[R["length"]], r[R["speed"]] = trajectory.length, trajectory.settings.speed
    r[R["end_arc"]] = trajectory.length - COMPLETION_TOLERANCE  # metrics.reached_end
    segments = trajectory._segments
    r[R["n_segments"]] = len(segments)
    r[R["segments"]:R["segments"] + 6 * len(segments)] = [v for (sx, sy), (dx, dy), start, length in segments
                                                          for v in (sx, sy, dx, dy, start, length)]
    r[R["controller"]] = CONTROLLERS[name]
    r[R["gain"]:R["gain"] + 4] = gains
    T = controller.context.period
    r[R["period"]] = T
    for key, values in zip(("u_min", "u_max", "du_min", "du_max"), controller.context.constraints.arrays(T)):
        r[R[key]:R[key] + 3] = values
    r[R["inverse_mem"]] = inverse._call_args[4].value
    r[R["nstep"]], r[R["latency"]], r[R["n_loads"]] = plant._nstep, plant.settings.latency_steps, len(plant._kernel.loads)
    r[R["settle_steps"]], r[R["steps"]], r[R["noisy"]] = settle_steps, steps, float(plant._noisy)
    return r


def _record(plant, controller, name, chunks, x, ring, latency) -> LoopRecord:
    """The chunks as one record; the plant and the controller left as the Python leaves them."""
    columns = [np.concatenate(parts) if len(parts) > 1 else parts[0].copy() for parts in zip(*chunks)]
    t, xi, q, u, loop, force, flags, loads, xpos, xquat, diagnostic = columns
    names = plant._kernel._pin_names
    pins = {pin: loads[:, 2 * i:2 * i + 2].copy() for i, pin in enumerate(names)}
    last = plant.true_measurement = plant._native_measurement(plant._native_pins())  # the buffers hold the last state
    signals = {}
    if plant.axles is not None:
        signals = {"axle_front": loads[:, -2].copy(), "axle_rear": loads[:, -1].copy()}
    stops = [tuple(n for n, f in zip(STOP_NAMES, row) if f) if any(row) else () for row in flags.tolist()]
    if latency:  # the commands still on their way, oldest first
        head, pending = int(x[X["ring_head"]]), ring.reshape(-1, 3)
        plant._latency = deque(pending[(head + i) % latency].copy() for i in range(latency))
    if name == "pid":
        controller._sum = x[X["sum"]:X["sum"] + 3].tolist()
        controller._last_error = x[X["last"]:X["last"] + 3].tolist() if x[X["has_last"]] else None
    return LoopRecord(t, xi, q, u, loop, force, stops, xpos, xquat, pins, signals,
                        {DIAGNOSTIC[name]: diagnostic}, last)
