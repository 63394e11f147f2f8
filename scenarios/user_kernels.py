"""Compiled (numba) per-step arithmetic of the simulated user (:mod:`.simulated_user`).

:func:`step` is the part of :meth:`SimulatedUser.act` after the eye's look: the request acted
on (a path intent's wants kept, one a step, and read ``reaction_time`` late, with a
compensating user's extra), the timed histories of what the user saw and where their hand
was, the perceived style (where a hand-free user's step ends), the slope learner and the
slider doubt, the submovement, the corruption and the effort counts.
Its state lives in flat arrays laid out by :mod:`.user_state` (the Python objects of
:mod:`.user_learning` hold the same numbers on the plain-Python path). Every line does the
IEEE operations of the Python code it mirrors, in its order (numba's default
``fastmath=False``: no fused multiply-add, no reassociation); Python's ``max(a, b)`` and
``min(a, b)`` are :func:`_max` and :func:`_min` (the first argument unless the second is
strictly greater, or less: NaNs and signed zeros as Python has them), and a history's lookup
is CPython's ``bisect_right``. ``tests/scenarios/test_user_kernels.py`` holds the two paths
equal on random personas and views, ``tests/benchmark/test_episode_equivalence.py`` on whole
episodes.

Importing this module imports numba; :mod:`.simulated_user` does so on the first
:meth:`~SimulatedUser.reset` and keeps its plain-Python path where numba is missing or
``ACORD_BENCH_NUMPY_KERNELS=1``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from acord_bench import kernel_cache  # noqa: F401  (its cache stamp covers the kernels called)

# the layout (:mod:`.user_state` names the same slots)
# constants
C_DT, C_PERCEPTION_DELAY, C_PERCEPTION_NOISE, C_LAPSE_CHANCE, C_LAPSE_DURATION = 0, 1, 2, 3, 4
C_EFFECTIVE_DELAY, C_LOOKBACK, C_REFRACTORY, C_THRESHOLD, C_GAIN = 5, 6, 7, 8, 9
C_MOTOR, C_CROSSOVER, C_DEAD_ZONE, C_SLIDER_SPEED, C_DONE_BELOW = 10, 11, 12, 13, 14
C_STILL, C_KIND, C_LAG, C_WINDOW, C_FORGET = 15, 16, 17, 18, 19
C_FLOOR, C_MIN_SLOPE, C_SIGNED, C_PRIOR, C_BLEND = 20, 21, 22, 23, 24
C_TOLERANCE, C_NEAR_END, C_PATIENCE, C_P_REPEAT, C_P_NOISE = 25, 26, 27, 28, 29
C_HORIZON = 30  # four: the view, the perceived style, the hand (x), the wants
C_REACTION, C_LOW, C_HIGH, C_SPAN, C_WANT_START, C_WANTS = 34, 35, 37, 39, 41, 43
N_CONSTANTS = 44
# state
S_X, S_PLAN, S_LAST_EVENT, S_LAPSE_UNTIL, S_HAS_ACTION = 0, 2, 4, 5, 6
S_ACTION, S_MOVING, S_SXX, S_SXY, S_PUSH_DIR = 7, 9, 10, 12, 14
S_PUSH_BEST, S_PINNED, S_IMPRESSION, S_PERCEIVED, S_SLOPE = 16, 18, 20, 22, 24
S_REQUEST, S_EXTRA = 26, 28
N_STATE = 30
# the draws after the constants and the state, in the one flat array :func:`step` takes: a
# row of DRAW_SIZE a step (user_draws.StepDraws fills them), the normals then the uniforms
D_DRAWS = N_CONSTANTS + N_STATE
DRAW_UNIFORM, DRAW_SIZE = 4, 9
# the histories (``hist[k, i]``: time and the two values of sample ``i`` of history ``k``)
H_VIEW, H_PERCEIVED, H_X, H_WANT = 0, 1, 2, 3
N_HISTORIES = 4
# the input kinds (a hand-free user's step ends with what they perceive)
K_NONE, K_JOYSTICK, K_SLIDERS = 0, 1, 2
# what :func:`step` returns in its flags
F_MOVING, F_CORRECTION, F_FULL = 1, 2, 8
F_CORRUPTION_SHIFT = 4  # (flags >> 4) & 3: 0 none, 1 lapse, 2 repeat, 3 noise


@njit(cache=True, nogil=True, inline="always")
def _max(a: float, b: float) -> float:
    """Python's ``max(a, b)`` of two floats."""
    return b if b > a else a


@njit(cache=True, nogil=True, inline="always")
def _min(a: float, b: float) -> float:
    """Python's ``min(a, b)`` of two floats."""
    return b if b < a else a


@njit(cache=True, nogil=True)
def _add(
    ht: np.ndarray,
    hv: np.ndarray,
    hn: np.ndarray,
    k: int | np.int64,
    t: float,
    v0: float,
    v1: float,
    horizon: float,
) -> None:
    """``History.add``: append, then drop all but one sample older than the horizon (the
    caller keeps room for the sample: :data:`F_FULL`)."""
    n = hn[k]
    if n >= ht.shape[1]:
        raise IndexError("a simulated user's history is full (StepState.grow makes room)")
    ht[k, n] = t
    hv[k, n, 0] = v0
    hv[k, n, 1] = v1
    n += 1
    cut = t - horizon
    drop = 0
    while n - drop > 2 and ht[k, drop + 1] <= cut:
        drop += 1
    if drop:
        for j in range(n - drop):
            ht[k, j] = ht[k, j + drop]
            hv[k, j, 0] = hv[k, j + drop, 0]
            hv[k, j, 1] = hv[k, j + drop, 1]
        n -= drop
    hn[k] = n


@njit(cache=True, nogil=True)
def _at(
    ht: np.ndarray, hv: np.ndarray, hn: np.ndarray, k: int | np.int64, t: float
) -> tuple[float, float]:
    """``History.at``: the latest sample at or before ``t`` (CPython's ``bisect_right``)."""
    x = t + 1e-9
    lo, hi = 0, hn[k]
    while lo < hi:
        mid = (lo + hi) // 2
        if x < ht[k, mid]:
            hi = mid
        else:
            lo = mid + 1
    i = lo - 1 if lo else 0
    return hv[k, i, 0], hv[k, i, 1]


@njit(cache=True, nogil=True)
def _slope(c: np.ndarray, s: np.ndarray, i: int | np.int64) -> float:
    """``SlopeLearner.slope()[i]``."""
    m = c[C_MIN_SLOPE]
    b = s[S_SXY + i] / s[S_SXX + i]
    if c[C_SIGNED] == 0.0:
        return _max(m, b)
    return (-1.0 if b < 0.0 else 1.0) * _max(m, abs(b))


@njit(cache=True, nogil=True, inline="always")
def _sign(v: float) -> float:
    return 1.0 if v > 0.0 else -1.0 if v < 0.0 else 0.0 if v == 0.0 else v


@njit(cache=True, nogil=True)
def _judge(
    c: np.ndarray, s: np.ndarray, t: float, e0: float, e1: float, a0: float, a1: float
) -> None:
    """``SliderDoubt.judge`` at the hand's ``x`` (in the state)."""
    blend, tolerance, near_end = c[C_BLEND], c[C_TOLERANCE], c[C_NEAR_END]
    for i in range(2):
        error = e0 if i == 0 else e1
        raw_aim = a0 if i == 0 else a1
        size = abs(error)
        hands_off = size <= c[C_THRESHOLD]
        s[S_IMPRESSION + i] += blend * (size - s[S_IMPRESSION + i])
        worse = s[S_IMPRESSION + i]
        k = s[S_X + i]
        want = 0.0 if hands_off else _sign(raw_aim - k)
        if want != s[S_PUSH_DIR + i]:
            s[S_PUSH_DIR + i] = want
            s[S_PUSH_BEST + i] = worse
        s[S_PUSH_BEST + i] = _min(s[S_PUSH_BEST + i], worse)
        pinned = (k >= 1.0 - near_end and raw_aim > 1.0) or (k <= near_end and raw_aim < 0.0)
        if not pinned or hands_off:
            s[S_PINNED + i] = math.nan
            continue
        if math.isnan(s[S_PINNED + i]):
            s[S_PINNED + i] = t
        stuck_for = t - s[S_PINNED + i]
        if stuck_for >= c[C_PATIENCE] and worse > s[S_PUSH_BEST + i] + tolerance:
            b = _slope(c, s, i)  # SlopeLearner.flip
            s[S_SXX + i] = c[C_PRIOR]
            s[S_SXY + i] = -b * c[C_PRIOR]
            s[S_PINNED + i] = math.nan
            s[S_PUSH_DIR + i] = 0.0


@njit(cache=True, nogil=True)
def _step(
    c: np.ndarray,
    s: np.ndarray,
    ht: np.ndarray,
    hv: np.ndarray,
    hn: np.ndarray,
    normal: np.ndarray,
    uniform: np.ndarray,
    t: float,
    style0: float,
    style1: float,
    want0: float,
    want1: float,
) -> tuple[float, float, float, int]:
    """:func:`step` on the flat array's parts and the histories' times and values."""
    low0, low1, span0, span1 = c[C_LOW], c[C_LOW + 1], c[C_SPAN], c[C_SPAN + 1]
    # the request acted on (SimulatedUser._acted_request), normalised
    if c[C_WANTS] != 0.0:  # a path intent's wants, one a step, as they were reaction_time ago
        _add(ht, hv, hn, np.int64(H_WANT), t, want0, want1, c[C_HORIZON + H_WANT])
        then = t - c[C_REACTION]
        if then < 0.0:
            a0, a1 = c[C_WANT_START], c[C_WANT_START + 1]
        else:
            a0, a1 = _at(ht, hv, hn, np.int64(H_WANT), then)
        e0, e1 = s[S_EXTRA], s[S_EXTRA + 1]
        if e0 != 0.0 or e1 != 0.0:  # SimulatedUser._intended: within the axes
            a0 = _min(_max(a0 + e0, low0), c[C_HIGH])
            a1 = _min(_max(a1 + e1, low1), c[C_HIGH + 1])
    else:  # the request as the user made it (physical)
        a0, a1 = want0, want1
    req0, req1 = (a0 - low0) / span0, (a1 - low1) / span1
    s[S_REQUEST], s[S_REQUEST + 1] = req0, req1
    # what the user sees, normalised (SimulatedUser._normalised)
    view0, view1 = (style0 - low0) / span0, (style1 - low1) / span1
    if math.isfinite(view0) and math.isfinite(view1):
        _add(ht, hv, hn, np.int64(H_VIEW), t, view0, view1, c[C_HORIZON + H_VIEW])
    elif hn[H_VIEW] == 0:
        _add(ht, hv, hn, np.int64(H_VIEW), t, req0, req1, c[C_HORIZON + H_VIEW])
    shown0, shown1 = _at(ht, hv, hn, np.int64(H_VIEW), t - c[C_PERCEPTION_DELAY])
    noise = c[C_PERCEPTION_NOISE]
    p0, p1 = shown0 + noise * normal[0], shown1 + noise * normal[1]
    s[S_PERCEIVED], s[S_PERCEIVED + 1] = p0, p1
    _add(ht, hv, hn, np.int64(H_PERCEIVED), t, p0, p1, c[C_HORIZON + H_PERCEIVED])
    kind = c[C_KIND]
    if kind == K_NONE:  # hands free: what they perceive, nothing more
        return 0.0, 0.0, 0.0, _full(ht, hn)
    dt = c[C_DT]
    if t >= s[S_LAPSE_UNTIL] and uniform[0] < c[C_LAPSE_CHANCE]:
        s[S_LAPSE_UNTIL] = t + c[C_LAPSE_DURATION]
    lapsed = t < s[S_LAPSE_UNTIL]
    x0, x1 = s[S_X], s[S_X + 1]
    if hn[H_X] == 0:
        _add(ht, hv, hn, np.int64(H_X), t - dt, x0, x1, c[C_HORIZON + H_X])
    if not lapsed:  # SlopeLearner.update
        lag, window, forget, floor = c[C_LAG], c[C_WINDOW], c[C_FORGET], c[C_FLOOR]
        xn0, xn1 = _at(ht, hv, hn, np.int64(H_X), t - lag)
        xt0, xt1 = _at(ht, hv, hn, np.int64(H_X), t - lag - window)
        yn0, yn1 = _at(ht, hv, hn, np.int64(H_PERCEIVED), t)
        yt0, yt1 = _at(ht, hv, hn, np.int64(H_PERCEIVED), t - window)
        for i in range(2):
            x = (xn0 - xt0) if i == 0 else (xn1 - xt1)
            y = (yn0 - yt0) if i == 0 else (yn1 - yt1)
            sxx = forget * s[S_SXX + i] + x * x * dt
            sxy = forget * s[S_SXY + i] + x * y * dt
            if sxx < floor:
                scale = floor / sxx
                sxx, sxy = sxx * scale, sxy * scale
            s[S_SXX + i], s[S_SXY + i] = sxx, sxy
    slope0, slope1 = _slope(c, s, np.int64(0)), _slope(c, s, np.int64(1))

    # what the user believes the style is now, and the error they would correct
    seen0, seen1 = _at(
        ht, hv, hn, np.int64(H_PERCEIVED), t - (c[C_EFFECTIVE_DELAY] - c[C_PERCEPTION_DELAY])
    )
    xb0, xb1 = _at(ht, hv, hn, np.int64(H_X), t - c[C_LOOKBACK])
    e0 = req0 - (seen0 + slope0 * (x0 - xb0))
    e1 = req1 - (seen1 + slope1 * (x1 - xb1))
    sliders = kind == K_SLIDERS
    if sliders and not lapsed:
        _judge(c, s, t, e0, e1, x0 + e0 / slope0, x1 + e1 / slope1)
        slope0, slope1 = _slope(c, s, np.int64(0)), _slope(c, s, np.int64(1))

    started = False
    if lapsed:
        s[S_PLAN] = s[S_PLAN + 1] = 0.0
    elif t - s[S_LAST_EVENT] >= c[C_REFRACTORY] - 1e-9 and _max(abs(e0), abs(e1)) > c[C_THRESHOLD]:
        gain, motor = c[C_GAIN], c[C_MOTOR]
        s[S_PLAN] = gain * e0 * (1.0 + motor * normal[2])
        s[S_PLAN + 1] = gain * e1 * (1.0 + motor * normal[3])
        s[S_LAST_EVENT] = t
        started = True

    joystick = kind == K_JOYSTICK
    done_below, crossover = c[C_DONE_BELOW], c[C_CROSSOVER]
    f0 = f1 = 0.0
    for i in range(2):
        slope = slope0 if i == 0 else slope1
        plan = s[S_PLAN + i]
        rate = crossover * plan / slope  # dx/dt, the crossover law on the plan
        if joystick:
            f = _min(_max(rate, -1.0), 1.0)
            if abs(f) < c[C_DEAD_ZONE]:
                f = 0.0
            moved_x = f * dt
        else:
            speed = c[C_SLIDER_SPEED]
            f = _min(_max(rate, -speed), speed) * dt
            moved_x = f
        left = plan - slope * moved_x
        if i == 0:
            f0 = f
        else:
            f1 = f
        s[S_PLAN + i] = 0.0 if abs(left) < done_below or (joystick and f == 0.0) else left

    # the corruption (SimulatedUser._corrupt)
    if joystick:
        r0, r1 = 2.0 * uniform[3] - 1.0, 2.0 * uniform[4] - 1.0
    else:
        max_step = c[C_SLIDER_SPEED] * dt
        r0, r1 = max_step * (2.0 * uniform[3] - 1.0), max_step * (2.0 * uniform[4] - 1.0)
    if lapsed:
        corruption, o0, o1 = 1, 0.0, 0.0
    elif s[S_HAS_ACTION] != 0.0 and uniform[1] < c[C_P_REPEAT]:
        corruption, o0, o1 = 2, s[S_ACTION], s[S_ACTION + 1]
    elif uniform[2] < c[C_P_NOISE]:
        corruption, o0, o1 = 3, r0, r1
    else:
        corruption, o0, o1 = 0, f0, f1

    if joystick:
        s[S_HAS_ACTION], s[S_ACTION], s[S_ACTION + 1] = 1.0, o0, o1
        s[S_X], s[S_X + 1] = x0 + o0 * dt, x1 + o1 * dt
        still = c[C_STILL]
        moving = abs(o0) >= still or abs(o1) >= still
        effort = (abs(o0) + abs(o1)) * dt
    else:
        o0, o1 = _min(_max(x0 + o0, 0.0), 1.0), _min(_max(x1 + o1, 0.0), 1.0)
        m0, m1 = o0 - x0, o1 - x1
        s[S_HAS_ACTION], s[S_ACTION], s[S_ACTION + 1] = 1.0, m0, m1
        s[S_X], s[S_X + 1] = o0, o1
        moving = abs(m0) > 1e-12 or abs(m1) > 1e-12
        effort = abs(m0) + abs(m1)
    _add(ht, hv, hn, np.int64(H_X), t, s[S_X], s[S_X + 1], c[C_HORIZON + H_X])

    s[S_SLOPE], s[S_SLOPE + 1] = slope0, slope1  # SlopeLearner.slope() after the step
    correction = moving and (s[S_MOVING] == 0.0 or started)
    s[S_MOVING] = 1.0 if moving else 0.0
    flags = (F_MOVING if moving else 0) | (F_CORRECTION if correction else 0)
    flags |= corruption << F_CORRUPTION_SHIFT
    return o0, o1, effort, flags | _full(ht, hn)


@njit(cache=True, nogil=True)
def step(
    flat: np.ndarray,
    hist: np.ndarray,
    counts: np.ndarray,
    row: int,
    t: float,
    style0: float,
    style1: float,
    want0: float,
    want1: float,
) -> tuple[float, float, float, int]:
    """One step of the user after their look (``style``: the (press, pitch) their eye reads,
    physical; nan where nothing was read) and what they want: with ``C_WANTS`` set, the
    request of a path intent at this step's progress (``want``, physical, before any extra),
    which the step keeps and acts on ``C_REACTION`` seconds late with the extra in the state
    (``S_EXTRA``); else the request they act on (physical). The constants, the state and
    the draws are in ``flat``: the step's in row ``row`` of those from ``D_DRAWS`` on
    (``DRAW_SIZE`` each: the perception and motor noise, then from ``DRAW_UNIFORM`` the lapse,
    repeat and noise draws and the random action); the histories in ``hist``
    (``(N_HISTORIES, capacity, 3)``) with their sample ``counts``.
    Returns the input (two floats: a joystick's deflection or the sliders' positions; zeros
    for a hand-free user), the step's effort and the flags (``F_*``). Three arrays, not
    seven: each array an argument costs the call a fraction of a microsecond."""
    d = D_DRAWS + DRAW_SIZE * row
    return _step(
        flat[:N_CONSTANTS],
        flat[N_CONSTANTS:D_DRAWS],
        hist[:, :, 0],
        hist[:, :, 1:],
        counts,
        flat[d : d + DRAW_UNIFORM],
        flat[d + DRAW_UNIFORM : d + DRAW_SIZE],
        t,
        style0,
        style1,
        want0,
        want1,
    )


@njit(cache=True, nogil=True)
def fill_draws(rng: np.random.Generator, rows: np.ndarray) -> None:
    """:meth:`.user_draws.StepDraws.fill` compiled: each row's ``DRAW_UNIFORM`` standard
    normals, then its uniforms, drawn from ``rng`` row by row (numba's Generator runs numpy's
    own ziggurat and its 53-bit doubles on the generator's bit stream: the same numbers, the
    generator left in the same state; tests/scenarios/test_user_draws.py)."""
    for i in range(rows.shape[0]):
        for j in range(DRAW_UNIFORM):
            rows[i, j] = rng.standard_normal()
        for j in range(DRAW_UNIFORM, rows.shape[1]):
            rows[i, j] = rng.random()


@njit(cache=True, nogil=True)
def _full(ht: np.ndarray, hn: np.ndarray) -> int:
    """``F_FULL`` when a history has room for one more sample only (the caller grows them)."""
    cap = ht.shape[1]
    for k in range(hn.shape[0]):
        if hn[k] >= cap - 1:
            return F_FULL
    return 0


__all__ = ["fill_draws", "step"]
