"""Type stubs of `dsreach`, the Python bindings of the dsreach Rust crates.

Equations are named as in the paper (Vats, Xia and Figueroa, "A Reachability-based Safety
Certificate for Dynamical System Motion Policies") and docs/math.md. SI units throughout
(metres, seconds, radians). States are float arrays of shape (N,) or batches (n, N), N = 2 or 3;
any real dtype is accepted (cast to float64), other dtypes raise `DtypeError`, wrong shapes
`ShapeError`. The GIL is released while Rust works.
"""

from typing import Literal, Optional, Sequence, Tuple, Union as _U, overload

import numpy as np
import numpy.typing as npt

ArrayLike = npt.ArrayLike
Array = npt.NDArray[np.float64]
ObstacleLike = _U["Obstacle", Sequence["Obstacle"]]

__version__: str

class DsreachError(Exception):
    """Base class of every dsreach error; `kind` names the Rust error variant."""
    kind: str

class ModelError(DsreachError, ValueError):
    """A DS or its certificate was rejected (ds-models)."""

class GeometryError(DsreachError, ValueError):
    """An obstacle was rejected (geometry)."""

class ValueFunctionError(DsreachError, ValueError):
    """A value function could not be built or evaluated (reach-value)."""

class FilterError(DsreachError, ValueError):
    """A filter could not be built or could not run a tick (safety-qp)."""

class LearningError(DsreachError, ValueError):
    """Learning or importing a DS failed (ds-learn)."""

class SimulationError(DsreachError, ValueError):
    """A closed-loop simulation's settings were rejected (closed-loop)."""

class DatasetError(DsreachError):
    """A dataset file could not be found, read or checked (datasets)."""

class ShapeError(DsreachError, ValueError):
    """An array argument has the wrong shape."""

class DtypeError(DsreachError, TypeError):
    """An array argument is not an array of real numbers."""

# ---------------------------------------------------------------- DS policies (ds-models)

class DynamicalSystem:
    """A stable DS x_dot = f(x) with attractor x* and a checked stability certificate
    (Sec. "Dynamical Systems", Eq. stability: V_L_dot <= -alpha_L V_L)."""

    @property
    def dim(self) -> int: ...
    @property
    def attractor(self) -> Array:
        """x* (Assumption 1), shape (N,)."""
    @property
    def decay_rate(self) -> float:
        """alpha_L of the certificate (Eq. stability), 1/s."""
    @property
    def has_closed_form(self) -> bool:
        """Whether phi_tau(x) is known in closed form (Sec. "Analytical DS")."""
    def f(self, x: ArrayLike) -> Array:
        """f(x) (m/s): (N,) -> (N,), (n, N) -> (n, N); NaN at a non-finite state."""
    def jacobian(self, x: ArrayLike) -> Array:
        """J_f(x) (1/s): (N,) -> (N, N), (n, N) -> (n, N, N)."""
    @overload
    def lyapunov(self, x: Sequence[float]) -> float: ...
    @overload
    def lyapunov(self, x: ArrayLike) -> _U[float, Array]:
        """V_L(x) of the certificate (Eq. stability)."""
    def flow(self, x: ArrayLike, tau: float) -> Array:
        """phi_tau(x), the closed-form flow (Sec. "Analytical DS"); ModelError without one."""

class LinearDs(DynamicalSystem):
    """x_dot = A (x - x*) for a Hurwitz A (Sec. "Analytical DS"); certificate from the
    Lyapunov equation A^T P + P A = -Q."""

    def __init__(self, a: ArrayLike, attractor: ArrayLike) -> None: ...
    @property
    def a(self) -> Array: ...

class SpiralDs(DynamicalSystem):
    """The planar spiral with eigenvalues -decay_rate +- i angular_rate (Sec. "Analytical DS")."""

    def __init__(self, decay_rate: float, angular_rate: float, attractor: Optional[ArrayLike] = None) -> None: ...

class LpvDs(DynamicalSystem):
    """The LPV-DS x_dot = sum_k gamma_k(x) A_k (x - x*) (Sec. "LPV-DS"), certified on
    construction by V_L = (x - x*)^T P (x - x*)."""

    def __init__(
        self,
        priors: ArrayLike,
        means: ArrayLike,
        covariances: ArrayLike,
        matrices: ArrayLike,
        attractor: ArrayLike,
        lyapunov_matrix: ArrayLike,
    ) -> None: ...
    @staticmethod
    def from_json(text: str) -> "LpvDs":
        """Our model JSON (schema ds_models::LpvDsParameters; `cargo xtask fit-lpvds`)."""
    @staticmethod
    def from_lpvds_json(text: str) -> "LpvDs":
        """The JSON of the public Python `lpvds` package (K, M, Prior, Mu, Sigma, A, attractor, [P]; M = 2 or 3).

        Without P a common Lyapunov matrix is searched (Eq. eqn_stability). Raises DatasetError for a
        corrupt file or a wrong declared size, LearningError when no common Lyapunov matrix exists."""
    def to_json(self) -> str: ...
    @property
    def components(self) -> int:
        """K, the number of GMM components."""

class StableNode(DynamicalSystem):
    """The stable Neural ODE (Sec. "Neural ODE"): a nominal MLP projected onto
    grad V_L . f <= -alpha_L V_L, V_L an ICNN + eps ||x - x*||^2."""

    def __init__(self, weights_json: str) -> None: ...
    @staticmethod
    def from_json(text: str) -> "StableNode": ...

# ---------------------------------------------------------------- obstacles (geometry)

class Obstacle:
    """A safety function h(x): the signed distance to the obstacle, negative inside
    (Sec. "Backward Reachability and the Value Function", failure set {h < 0})."""

    @property
    def dim(self) -> int: ...
    def h(self, x: ArrayLike) -> Tuple[_U[float, Array], Array]:
        """(h, grad h): float and (N,) for one state, (n,) and (n, N) for a batch; NaN at a
        non-finite state."""

class Ball(Obstacle):
    def __init__(self, centre: ArrayLike, radius: float) -> None: ...

class Box(Obstacle):
    """An oriented box; `rotation` columns are its axes (default axis-aligned)."""
    def __init__(self, centre: ArrayLike, half_extents: ArrayLike, rotation: Optional[ArrayLike] = None) -> None: ...

class Capsule(Obstacle):
    def __init__(self, a: ArrayLike, b: ArrayLike, radius: float) -> None: ...

class StarShape(Obstacle):
    """Planar flower r(phi) = mean_radius + amplitude cos(lobes (phi - orientation))."""
    def __init__(self, centre: ArrayLike, mean_radius: float, amplitude: float, lobes: int, orientation: float = 0.0) -> None: ...

class ConvexPolygon(Obstacle):
    def __init__(self, points: ArrayLike) -> None: ...

class ConvexPolyhedron(Obstacle):
    def __init__(self, points: ArrayLike) -> None: ...

class Union(Obstacle):
    """Hard min of the members' h."""
    def __init__(self, obstacles: Sequence[Obstacle]) -> None: ...

class SmoothUnion(Obstacle):
    """Softmin of the members' h, below the hard min by at most ln(k)/sharpness."""
    def __init__(self, obstacles: Sequence[Obstacle], sharpness: float) -> None: ...

class Inflated(Obstacle):
    """h - margin."""
    def __init__(self, obstacle: Obstacle, margin: float) -> None: ...

# ---------------------------------------------------------------- value functions (reach-value)

class ValueFunction:
    """V(x) = min over tau in [0, T(x)] of h(phi_tau(x)) (Eq. truncated-value; capped at h_eta by
    default); {V >= 0} is the maximal forward-invariant subset of {h >= 0} (Proposition 1)."""

    @property
    def dim(self) -> int: ...
    def evaluate(self, x: ArrayLike, on_error: Literal["raise", "nan"] = "raise") -> Tuple[_U[float, Array], Array, _U[float, Array]]:
        """(V, grad V, tau*): floats and (N,) for one state, (n,), (n, N), (n,) for a batch.
        grad V is exact (with the horizon-end term); tau* in s (NaN for a learned V)."""
    def details(self, x: ArrayLike) -> dict:
        """value, gradient, time, kind ("start", "interior", "horizon_end", "capped", "learned",
        "bound"), tie, head_on, horizon T(x)."""
    def __call__(self, x: ArrayLike) -> float: ...

class ClosedFormValue(ValueFunction):
    """V for a DS with a closed-form flow (Sec. "Analytical DS"), certified minimum search."""
    def __init__(self, ds: DynamicalSystem, obstacle: ObstacleLike, *, eta: float = 0.01, cap: bool = True, paper_horizon: bool = False, value_tolerance: float = 1e-7) -> None: ...

class RolloutValue(ValueFunction):
    """V for any DS: Dormand-Prince 5(4) with the variational equation dS/dt = J_f S."""
    def __init__(self, ds: DynamicalSystem, obstacle: ObstacleLike, *, eta: float = 0.01, cap: bool = True, paper_horizon: bool = False, value_tolerance: float = 1e-7, relative_tolerance: float = 1e-8, absolute_tolerance: float = 1e-10, max_steps: int = 100000) -> None: ...

class SoftminValue(ValueFunction):
    """The SE(3) section's softmin over `samples` rollout points with sharpness beta, minus the
    sampling gap (a lower bound of the rollout minimum)."""
    def __init__(self, ds: DynamicalSystem, obstacle: ObstacleLike, samples: int, sharpness: float, *, eta: float = 0.01, paper_horizon: bool = False) -> None: ...

class LearnedValue(ValueFunction):
    """V_theta of the Neural ODE section (an approximation without invariance guarantee)."""
    def __init__(self, weights_json: str, ds: DynamicalSystem, obstacle: ObstacleLike) -> None: ...

def value(
    ds: DynamicalSystem,
    obstacles: ObstacleLike,
    x: ArrayLike,
    *,
    method: Literal["auto", "closed_form", "rollout", "softmin"] = "auto",
    eta: float = 0.01,
    samples: Optional[int] = None,
    sharpness: Optional[float] = None,
    on_error: Literal["raise", "nan"] = "raise",
) -> Tuple[_U[float, Array], Array, _U[float, Array]]:
    """(V, grad V, tau*) (Eq. truncated-value) with a value function built for this call."""

def value_grid(value: ValueFunction, x_range: Tuple[float, float], y_range: Tuple[float, float], nx: int, ny: int) -> Tuple[Array, Array, Array]:
    """(xs (nx,), ys (ny,), V (ny, nx)) over a 2-D grid, in parallel; NaN where not certified."""

# ---------------------------------------------------------------- filters (safety-qp)

Status = str  # "passthrough" | "corrected" | "infeasible:priority:<kept>" | "infeasible:stop"

class Filter:
    """A safety filter (Sec. "The Safety Filter"): x -> f(x) + u."""

    @property
    def dim(self) -> int: ...
    @overload
    def filter(self, x: Sequence[float]) -> Tuple[Array, Array, Status]: ...
    @overload
    def filter(self, x: ArrayLike) -> Tuple[Array, Array, _U[Status, list]]:
        """(command, correction u, status); a batch (n, N) runs n ticks in order."""
    def reset(self) -> None: ...

class BarrierFilter(Filter):
    """The default filter over k obstacles: a CBF on each V_i (Eq. qp-safety), h rows while
    recovering from V_i < 0, optional Lyapunov slack (Eq. qp-safety1)."""
    def __init__(
        self,
        values: _U[ValueFunction, Sequence[ValueFunction]],
        *,
        value_gain: float = 1.0,
        safety_gain: float = 3.0,
        safety_margin: float = 0.01,
        recovery: Literal["escape", "plain", "imminent"] = "escape",
        escape_clearance: float = 0.02,
        escape_max_speed: float = 1.0,
        within: Optional[float] = None,
        lyapunov_gain: Optional[float] = None,
        slack_weight: Optional[float] = None,
        infeasible: Literal["priority", "stop"] = "priority",
    ) -> None: ...

class CbfOnV(Filter):
    """Eq. (qp-safety) alone: grad V . (f + u) + alpha_V V >= 0."""
    def __init__(self, value: ValueFunction, *, value_gain: float = 1.0, infeasible: Literal["priority", "stop"] = "priority") -> None: ...

class StackedFilter(Filter):
    """CBF-on-V + CBF-on-h (Sec. "Saddle point removal")."""
    def __init__(self, value: ValueFunction, *, value_gain: float = 1.0, safety_gain: float = 3.0, infeasible: Literal["priority", "stop"] = "priority") -> None: ...

class LyapunovSlackFilter(Filter):
    """Eq. (qp-safety1): CBF-on-V with grad V_L . (f + u) + alpha_VL V_L <= delta."""
    def __init__(self, value: ValueFunction, *, lyapunov_gain: float, slack_weight: float, value_gain: float = 1.0, infeasible: Literal["priority", "stop"] = "priority") -> None: ...

class CbfOnH(Filter):
    """The geometric baseline (Sec. "Geometric CBF"): grad h . (f + u) + alpha_h h >= 0."""
    def __init__(self, ds: DynamicalSystem, obstacle: ObstacleLike, *, safety_gain: float) -> None: ...

class ModulationFilter(Filter):
    """The modulation baseline (Sec. "Modulation"): x_dot = M(x) f(x), balls and star shapes."""
    def __init__(self, ds: DynamicalSystem, obstacles: ObstacleLike, *, tail_effect: Literal["unmodulated", "present", "removed"] = "unmodulated") -> None: ...

class Nominal(Filter):
    """No filter: u = 0."""
    def __init__(self, ds: DynamicalSystem, obstacle: ObstacleLike) -> None: ...

# ---------------------------------------------------------------- learning and data

def fit_lpvds(
    positions: _U[ArrayLike, Sequence[ArrayLike]],
    velocities: _U[ArrayLike, Sequence[ArrayLike]],
    attractor: Optional[ArrayLike] = None,
    *,
    seed: Optional[int] = None,
    max_components: Optional[int] = None,
    direction_weight: Optional[float] = None,
) -> LpvDs:
    """A certified LPV-DS fitted to planar demonstrations (Sec. "LPV-DS")."""

def load_lasa(name: str, data_dir: Optional[str] = None) -> dict:
    """A LASA shape in SI units: name, dt, path, demonstrations [{times, positions, velocities}]."""

def load_clfd(task: str, data_dir: Optional[str] = None) -> list:
    """A CLFD task in SI units: [{positions (T, 3), orientations (T, 4) w, x, y, z}]."""

# ---------------------------------------------------------------- closed loop (closed-loop)

class Trace:
    """A closed-loop run: samples per RK4 step and how it ended."""
    def arrays(self) -> dict: ...
    @property
    def outcome(self) -> str: ...
    @property
    def reached(self) -> bool: ...
    @property
    def lowest_safety(self) -> float: ...
    def __len__(self) -> int: ...

def simulate(ds: DynamicalSystem, filter: Filter, x0: ArrayLike, *, step: float, duration: float, goal_tolerance: float, stall_speed: float, stop_at_goal: bool = False) -> Trace:
    """RK4 of x_dot = filter(x) from x0, the filter at every stage."""

def metrics(run: Trace, nominal: Trace, *, intervention_threshold: float, boundary_band: float = 0.1) -> dict:
    """Table I's metrics (intervention rate, total effort, peak correction, path deviation,
    min h) and the SE(3) table's."""
