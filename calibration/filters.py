"""Kalman filters for the 6-D wrench ``[fx fy fz tx ty tz]`` (N, N*m), one step per sample.

The recorder filters the compensated F/T wrench of every episode with
:class:`SteadyStateWrenchKalman` (``/ft/wrench/filtered``); the learning core
reads its force from that channel.

Kalman model (per axis, the six axes independent), "constant rate":
state ``[w, dw/dt]``; ``w_k+1 = w_k + dt dw_k``, ``dw_k+1 = dw_k + a_k dt``
with ``a_k`` a white, piecewise-constant "wrench acceleration" of standard
deviation ``sigma_a`` (filterpy's ``Q_discrete_white_noise``); the sensor
measures ``w`` with white noise ``sigma_z``. ``sigma_z`` per axis is the
Mini45's one-sample noise (HARDWARE.md section 3: 0.02 N Fx/Fy, 0.05 N Fz,
0.5 mN*m torques). The process noise is a design choice, not a sensor
figure: ``sigma_a = (2 pi f_bw)^2 sigma_z`` makes every axis a filter of
natural frequency about ``f_bw`` (the steady-state filter of this model
has poles with damping about 1/sqrt(2) and a zero, hence about 19 % step
overshoot); its rate estimate is the smoothed derivative, for thresholds
on dF/dt.

The model is time-invariant, so the Kalman gain converges to a constant.
:class:`SteadyStateWrenchKalman` computes that gain once at construction
(discrete Riccati equation, scipy) and then each step is four in-place
vector operations: about 3 us per step measured on the 2-core lab machine.
filterpy's generic ``KalmanFilter`` with 12 states measured about 23 us per
step (predict + update: matrix products, an inversion and a covariance
update, a few dozen temporary arrays every step). That fits in the 1 ms
cycle but is 8-9x the cost and allocates per step, and the covariance it
propagates converges to the constant the steady-state form starts with, so
the recorder uses the steady-state form (:meth:`SteadyStateWrenchKalman.filter_cycles`
takes a batch of link cycles); :class:`GenericWrenchKalman` keeps the
filterpy filter for offline use (or changing noise) and as the reference
the steady-state form is tested against. A cycle without an F/T sample only
predicts; the steady-state form then keeps its constant gain where the exact
filter's gain would grow a little for the next sample (tested with one
sample in ten missing: about 6 % more error than the exact filter).
"""

from __future__ import annotations

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import block_diag, solve_discrete_are

from calibration.errors import CalibrationError

MINI45_NOISE_STD = (0.02, 0.02, 0.05, 0.0005, 0.0005, 0.0005)  # N, N*m, one sample
DEFAULT_BANDWIDTH_HZ = 20.0


def _check_rate(dt_s: float, frequency_hz: float, name: str) -> None:
    if not dt_s > 0.0:
        raise CalibrationError(f"the sample period must be positive, got {dt_s} s")
    if not 0.0 < frequency_hz < 0.5 / dt_s:
        raise CalibrationError(
            f"{name} must be between 0 and the Nyquist frequency {0.5 / dt_s:g} Hz, got {frequency_hz} Hz"
        )


def _as_noise_std(measurement_std: ArrayLike) -> NDArray[np.float64]:
    sigma = np.asarray(measurement_std, dtype=float)
    if sigma.shape != (6,) or not np.all(sigma > 0.0):
        raise CalibrationError(f"measurement noise must be 6 positive standard deviations, got {sigma.tolist()}")
    return sigma


def _as_sample(z: ArrayLike) -> NDArray[np.float64]:
    w = np.asarray(z, dtype=float)
    if w.shape != (6,):
        raise CalibrationError(f"a wrench sample has 6 elements [fx .. tz], got shape {w.shape}")
    return w


class ConstantRateModel:
    """Per-axis matrices of the constant-rate model (see the module docstring)."""

    def __init__(self, dt_s: float, bandwidth_hz: float, measurement_std: ArrayLike = MINI45_NOISE_STD) -> None:
        _check_rate(dt_s, bandwidth_hz, "the bandwidth")
        self.dt_s = dt_s
        self.bandwidth_hz = bandwidth_hz
        self.measurement_std = _as_noise_std(measurement_std)
        self.acceleration_std = (2.0 * np.pi * bandwidth_hz) ** 2 * self.measurement_std
        self.F = np.array([[1.0, dt_s], [0.0, 1.0]])
        self.H = np.array([[1.0, 0.0]])

    def Q(self, axis: int) -> NDArray[np.float64]:
        return Q_discrete_white_noise(dim=2, dt=self.dt_s, var=float(self.acceleration_std[axis] ** 2))

    def R(self, axis: int) -> NDArray[np.float64]:
        return np.array([[self.measurement_std[axis] ** 2]])

    def steady_state(self, axis: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Steady-state gain K (2,) and a-posteriori covariance (2, 2) of one axis."""
        P_prior = solve_discrete_are(self.F.T, self.H.T, self.Q(axis), self.R(axis))
        S = self.H @ P_prior @ self.H.T + self.R(axis)
        K = (P_prior @ self.H.T / S).ravel()
        P_post = (np.eye(2) - np.outer(K, self.H)) @ P_prior
        return K, P_post


class SteadyStateWrenchKalman:
    """Constant-rate Kalman filter with the converged gain; ``step(z)`` per sample.

    The first sample initialises the estimate (rate zero). With the default
    20 Hz bandwidth at 1 kHz a step rises to 90 % in about 8 ms, overshoots
    by about 19 % (the price of tracking ramps without lag) and settles to
    within 5 % in about 35 ms; the noise variance of a constant signal
    drops about 8-fold (standard deviation about 2.8-fold).
    """

    def __init__(
        self,
        dt_s: float = 0.001,
        bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ,
        measurement_std: ArrayLike = MINI45_NOISE_STD,
    ) -> None:
        self.model = ConstantRateModel(dt_s, bandwidth_hz, measurement_std)
        gains, covariances = zip(*(self.model.steady_state(axis) for axis in range(6)))
        self._gain_wrench = np.array([k[0] for k in gains])
        self._gain_rate = np.array([k[1] for k in gains])
        self.posterior_covariances = np.array(covariances)
        self._dt = dt_s
        self._wrench = np.zeros(6)
        self._rate = np.zeros(6)
        self._innovation = np.zeros(6)
        self._started = False

    @property
    def rate(self) -> NDArray[np.float64]:
        """Estimated d(wrench)/dt, N/s and N*m/s."""
        return self._rate.copy()

    @property
    def estimate_std(self) -> NDArray[np.float64]:
        """Steady-state standard deviation of the wrench estimate under the model (N, N*m)."""
        return np.sqrt(self.posterior_covariances[:, 0, 0])

    def reset(self) -> None:
        self._started = False

    def filter_cycles(
        self, samples: ArrayLike, valid: ArrayLike, steps: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """N link cycles at once, same result as :meth:`step` / prediction per cycle.

        ``samples`` (N, 6) N, N*m; ``valid`` (N,) True where the cycle has a sample
        (other rows of ``samples`` are ignored); ``steps`` (N,) controller cycles
        since the previous row (1; more after lost datagrams; default all 1). A
        row without a sample is the prediction; rows before the first sample
        are NaN. Returns the estimates (N, 6).
        """
        z = np.asarray(samples, dtype=float)
        ok = np.asarray(valid, dtype=bool)
        if z.ndim != 2 or z.shape[1] != 6 or ok.shape != (len(z),):
            raise CalibrationError(f"need (N, 6) samples and (N,) flags, got shapes {z.shape} and {ok.shape}")
        advance = self._dt * (np.ones(len(z)) if steps is None else np.asarray(steps, dtype=float))
        out = np.full(z.shape, np.nan)
        wrench, rate, innovation = self._wrench, self._rate, self._innovation
        gain_wrench, gain_rate = self._gain_wrench, self._gain_rate
        correction = np.empty(6)
        for k in range(len(z)):
            if not self._started:
                if ok[k]:
                    wrench[:] = z[k]
                    rate[:] = 0.0
                    self._started = True
                    out[k] = wrench
                continue
            np.multiply(rate, advance[k], out=correction)
            wrench += correction
            if ok[k]:
                np.subtract(z[k], wrench, out=innovation)
                np.multiply(gain_wrench, innovation, out=correction)
                wrench += correction
                np.multiply(gain_rate, innovation, out=correction)
                rate += correction
            out[k] = wrench
        return out

    def step(self, z: ArrayLike) -> NDArray[np.float64]:
        """Take one sample (N, N*m), return the filtered wrench."""
        z = _as_sample(z)
        if not self._started:
            self._wrench[:] = z
            self._rate[:] = 0.0
            self._started = True
            return self._wrench.copy()
        wrench, rate, innovation = self._wrench, self._rate, self._innovation
        wrench += self._dt * rate
        np.subtract(z, wrench, out=innovation)
        wrench += self._gain_wrench * innovation
        rate += self._gain_rate * innovation
        return wrench.copy()


class GenericWrenchKalman:
    """The same model on filterpy's ``KalmanFilter`` (12 states, 6 measurements).

    About 8x the per-step cost of the steady-state form and allocating every
    step (see the module docstring); use it offline, or where the noise
    changes over time. The first sample initialises the
    state with the steady-state covariance, so it agrees with
    :class:`SteadyStateWrenchKalman` from the first step.
    """

    def __init__(
        self,
        dt_s: float = 0.001,
        bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ,
        measurement_std: ArrayLike = MINI45_NOISE_STD,
    ) -> None:
        self.model = ConstantRateModel(dt_s, bandwidth_hz, measurement_std)
        kf = KalmanFilter(dim_x=12, dim_z=6)
        kf.F = block_diag(*[self.model.F] * 6)
        kf.H = block_diag(*[self.model.H] * 6)
        kf.Q = block_diag(*[self.model.Q(axis) for axis in range(6)])
        kf.R = block_diag(*[self.model.R(axis) for axis in range(6)])
        self._initial_P = block_diag(*[self.model.steady_state(axis)[1] for axis in range(6)])
        self.kf = kf
        self._started = False

    @property
    def rate(self) -> NDArray[np.float64]:
        return self.kf.x[1::2, 0].copy()

    def reset(self) -> None:
        self._started = False

    def predict(self) -> NDArray[np.float64]:
        """A cycle without a sample: prediction only; returns the predicted wrench."""
        if self._started:
            self.kf.predict()
        return self.kf.x[0::2, 0].copy()

    def step(self, z: ArrayLike) -> NDArray[np.float64]:
        z = _as_sample(z)
        if not self._started:
            self.kf.x = np.zeros((12, 1))
            self.kf.x[0::2, 0] = z
            self.kf.P = self._initial_P.copy()
            self._started = True
        else:
            self.kf.predict()
            self.kf.update(z)
        return self.kf.x[0::2, 0].copy()
