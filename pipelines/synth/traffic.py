"""Traffic: objects that move independently of the camera (cars, pedestrians, cyclists).

Each object keeps to one lateral offset ``d`` of the path and moves along it at a constant
speed; objects of one stream share a speed, so none runs through another. Their poses at any
time come from the path in one vectorised pass (:func:`moving_poses`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .config import Layout, SceneConfig
from .meshes import car_mesh, cyclist_mesh, pedestrian_mesh
from .road import RoadProfile, ScenePath


@dataclass
class MovingObject:
    """An independently moving object driven along the path: ``s(t) = s0 + speed·t`` at offset ``d``."""

    oid: int
    kind: str  # car | pedestrian | cyclist
    s0: float
    speed: float  # m/s along the path; negative = against the camera's direction
    d: float
    tone: float  # albedo multiplier (paint colour in gray)
    #: a car on a cross road: it stays at arc length ``s0`` and moves across, ``d(t) = d + speed·t``
    crossing: bool = False

    def pose(self, path: ScenePath, t: float) -> np.ndarray | None:
        """World pose (4, 4) at time ``t`` s, or None once the object is off the path."""
        objs, T = moving_poses([self], path, t)
        return T[0] if objs else None


def moving_poses(objects: list[MovingObject], path: ScenePath, t: float) -> tuple[list[MovingObject], np.ndarray]:
    """World poses of all ``objects`` at time ``t`` in one vectorised pass (what
    :meth:`MovingObject.pose` gives one by one): the objects still on the path and their (K, 4, 4) poses."""
    if not objects:
        return [], np.zeros((0, 4, 4))
    s = np.array([o.s0 if o.crossing else o.s0 + o.speed * t for o in objects])
    d_all = np.array([o.d + o.speed * t if o.crossing else o.d for o in objects])
    on = (s >= path.s[0] + 5) & (s <= path.s[-1] - 5) & (np.abs(d_all) <= CROSSING_REACH)
    objs = [o for o, k in zip(objects, on) if k]
    if not objs:
        return [], np.zeros((0, 4, 4))
    p, tan, right = path.frame_at(s[on])
    d = d_all[on]
    pos = p + d[:, None] * right
    pos[:, 1] = path.ground_height(pos[:, [0, 2]])
    sign = np.where(np.array([o.speed for o in objs]) >= 0, 1.0, -1.0)
    crossing = np.array([o.crossing for o in objs])
    fwd = np.where(crossing[:, None], right, tan) * sign[:, None]
    yaw = np.arctan2(fwd[:, 0], fwd[:, 2])
    c, sn = np.cos(yaw), np.sin(yaw)
    T = np.zeros((len(objs), 4, 4))
    T[:, 0, 0], T[:, 0, 2], T[:, 1, 1], T[:, 2, 0], T[:, 2, 2] = c, sn, 1.0, -sn, c  # yaw_matrix, batched
    T[:, :3, 3] = pos
    T[:, 3, 3] = 1.0
    return objs, T


#: m either side of the path within which a crossing car is drawn (beyond it, it is off the cross road)
CROSSING_REACH = 80.0
#: m/s, the speed range of the cars crossing at a junction
CROSSING_SPEED = (5.0, 10.0)
#: m from the cross road's centre line to its lanes' (right-hand traffic)
CROSSING_LANE = 1.75

#: the mesh of each kind of moving object (in its own frame)
MESHES: dict[str, Callable[[], np.ndarray]] = {"car": car_mesh, "pedestrian": pedestrian_mesh, "cyclist": cyclist_mesh}


def make_traffic(
    path: ScenePath,
    profile: RoadProfile,
    conf: SceneConfig,
    seed: int,
    duration: float,
    stops: list[tuple[float, float, float]] | None = None,
) -> list[MovingObject]:
    """The moving objects of a sequence of ``duration`` s, drawn from ``seed``: cars in their lanes
    (road layout), pedestrians both ways, cyclists against the camera, cars crossing at the ego car's
    ``stops`` (:func:`crossing_cars`); ids 1, 2, … in drawing order."""
    rng = np.random.default_rng([seed, 23])
    span_lo, span_hi = path.s[0] + 10, path.s[-1] - 10
    length_km = (span_hi - span_lo) / 1000.0
    objects: list[MovingObject] = []

    def stream(kind, per_km, speed, d, spacing):
        """A lane of objects at one common speed, so that none runs through another."""
        n = rng.poisson(per_km * length_km)
        if n == 0:
            return
        starts = np.sort(rng.uniform(span_lo, span_hi, n))
        starts = starts[np.concatenate([[True], np.diff(starts) > spacing])]
        for s0 in starts:
            # start position so that the object is at s0 in the middle of the sequence
            objects.append(
                MovingObject(
                    0, kind, float(s0 - speed * duration / 2), float(speed), float(d), float(rng.uniform(0.35, 1.0))
                )
            )

    lw = profile.lane_width
    if conf.layout is Layout.ROAD:
        v_same = rng.uniform(*conf.car_speed)
        v_onc = rng.uniform(*conf.car_speed)
        if profile.lanes_left >= 2:
            stream("car", conf.cars_same_per_km, v_same, -lw, 12.0)
            stream("car", conf.cars_oncoming_per_km, -v_onc, -profile.lanes_left * lw, 12.0)
        elif profile.lanes_left == 1:
            stream("car", conf.cars_oncoming_per_km, -v_onc, -lw, 12.0)
    if conf.layout is Layout.ROAD:  # pedestrians on the sidewalks, cyclists on the left edge
        walk = {1: profile.road_hi + profile.shoulder / 2, -1: profile.road_lo - profile.shoulder / 2}
        cycle_d = profile.road_lo + 0.8
    else:  # park: keep to the path edges, clear of the camera in the middle
        half = (profile.road_hi - profile.road_lo) / 2
        walk = {1: half - 0.6, -1: -(half - 0.6)}
        cycle_d = -(half - 1.3)
    for direction in (1, -1):
        v_p = rng.uniform(*conf.pedestrian_speed) * direction
        stream("pedestrian", conf.pedestrians_per_km / 2, v_p, walk[direction], 2.0)
    v_c = rng.uniform(*conf.cyclist_speed)
    stream("cyclist", conf.cyclists_per_km, -v_c, cycle_d, 6.0)
    objects.extend(crossing_cars(conf, seed, stops or []))
    for k, o in enumerate(objects):
        o.oid = k + 1
    return objects


def crossing_cars(conf: SceneConfig, seed: int, stops: list[tuple[float, float, float]]) -> list[MovingObject]:
    """Cars crossing in front of the ego car while it stands: per stop ``(t_from, t_to, s)`` (seconds, arc
    length where it stands) a Poisson number (``crossing_cars_per_stop``) on a cross road
    ``crossing_distance`` ahead, each passing the path's centre line at a time drawn within the stand,
    right-hand traffic (a car going right keeps to the near lane). An own random stream: the other
    traffic does not move with these."""
    rng = np.random.default_rng([seed, 29])
    cars: list[MovingObject] = []
    if conf.crossing_cars_per_stop <= 0:
        return cars
    for t0, t1, s_stop in stops:
        n = rng.poisson(conf.crossing_cars_per_stop)
        passes = np.sort(rng.uniform(t0, t1, n))
        last = {1.0: -np.inf, -1.0: -np.inf}
        for t_pass in passes:
            direction = float(rng.choice([-1.0, 1.0]))
            speed = rng.uniform(*CROSSING_SPEED) * direction
            tone = float(rng.uniform(0.35, 1.0))
            if t_pass - last[direction] < 1.5:  # keep two cars of one lane apart
                continue
            last[direction] = t_pass
            s_lane = s_stop + conf.crossing_distance - direction * CROSSING_LANE
            cars.append(MovingObject(0, "car", float(s_lane), float(speed), float(-speed * t_pass), tone, True))
    return cars
