"""Contacts through pymunk: driving into a disc, a box and a wall ends in a collision."""

import math

import numpy as np
import pytest

from carnav_env.config import VehicleParams
from carnav_env.scenarios import Layout, box_polygon
from carnav_env.vehicle import integrate_with_centres, state_from_centre
from carnav_env.world import World

P = VehicleParams()


def _layout(circles=(), polygons=()):
    return Layout(
        np.array(circles, float).reshape(-1, 3),
        tuple(polygons),
        (0, 0, 0),
        (50, 0),
        (-10.0, -10.0, 20.0, 10.0),
    )


def _drive_until_contact(layout, walls=False):
    world = World(P)
    world.set_layout(layout, walls=walls)
    s = state_from_centre((0.0, 0.0, 0.0), 0.0, P)
    for _ in range(400):
        states, centres = integrate_with_centres(
            s, 1.0, 0.0, P.wheelbase, P.max_steer, 0.01, 5, True
        )
        k = world.first_collision(centres)
        if k >= 0:
            return centres[k]
        s = states[-1]
    return None


@pytest.mark.parametrize(
    "layout,walls,front_at",
    [
        (_layout(circles=[(8.0, 0.0, 1.0)]), False, 7.0),
        (_layout(polygons=[box_polygon(8.0, 0.0, 1.0, 1.0)]), False, 7.5),
        (_layout(), True, 20.0),
    ],
    ids=["disc", "box", "wall"],
)
def test_collision_when_driving_into(layout, walls, front_at):
    hit = _drive_until_contact(layout, walls)
    assert hit is not None
    front_edge = hit[0] + 0.5 * P.length
    # contact is detected within one physics step (1 cm at 1 m/s) of touching
    assert front_at <= front_edge < front_at + 0.011


def test_no_collision_when_passing_beside_and_reset_swaps_obstacles():
    world = World(P)
    world.set_layout(_layout(circles=[(8.0, 1.5, 1.0)]), walls=False)
    poses = np.array([[x, 0.0, 0.0] for x in np.linspace(0, 15, 300)])
    assert world.first_collision(poses) == -1  # 0.4 half-width + 1.0 radius < 1.5
    world.set_layout(_layout(circles=[(8.0, 1.3, 1.0)]), walls=False)
    assert world.first_collision(poses) >= 0
    world.set_layout(_layout(), walls=False)
    assert world.first_collision(poses) == -1
    assert len(world.space.shapes) == 1  # only the car remains


def test_rotated_footprint():
    world = World(P)
    world.set_layout(_layout(circles=[(0.0, 0.68, 0.1)]), walls=False)
    world.set_car_pose(0.0, 0.0, 0.0)
    assert not world.in_collision()  # 0.4 + 0.1 < 0.68 across
    world.set_car_pose(0.0, 0.0, math.pi / 2)
    assert world.in_collision()  # 0.6 + 0.1 > 0.68 along


def test_broad_phase_agrees_with_checking_every_pose():
    from carnav_env.scenarios import make_scenario

    rng = np.random.default_rng(0)
    world = World(P)
    layout = make_scenario("random", difficulty=1.0).sample(rng)
    world.set_layout(layout, walls=True)
    x0, y0, x1, y1 = layout.bounds
    disagreements = hits = 0
    for _ in range(3000):
        p0 = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-3, 3)])
        step = rng.uniform(-0.02, 0.02, (5, 3)).cumsum(axis=0)
        poses = p0 + step
        brute = -1
        for k, p in enumerate(poses):
            world.set_car_pose(*p)
            if world.in_collision():
                brute = k
                break
        fast = world.first_collision(poses, sweep=float(np.abs(step[:, :2]).sum()))
        disagreements += fast != brute
        hits += brute >= 0
    assert disagreements == 0 and hits > 50


def test_compiled_broad_phase_equals_pymunk_nearest_distance():
    """The broad phase's "clear" is exactly pymunk's nearest distance > reach."""
    from carnav_env.scenarios import make_scenario
    from carnav_env.world import _RAY_FILTER, _clear_of_obstacles

    rng = np.random.default_rng(3)
    world = World(P)
    layout = make_scenario("random", difficulty=1.0).sample(rng)
    world.set_layout(layout, walls=True)
    assert len(layout.polygons) > 0 and len(layout.circles) > 0
    x0, y0, x1, y1 = layout.bounds
    clear_count = 0
    for _ in range(4000):
        x, y = rng.uniform(x0 - 2, x1 + 2), rng.uniform(y0 - 2, y1 + 2)
        reach = rng.uniform(0.2, 3.0)
        hit = world.space.point_query_nearest((x, y), 100.0, _RAY_FILTER)
        d = 100.0 if hit is None else hit.distance  # negative inside a shape
        if abs(d - reach) < 1e-9:
            continue
        clear = _clear_of_obstacles(
            x, y, reach, world._bp_circles, world._bp_edges, world._bp_poly_start
        )
        assert clear == (d > reach), (x, y, reach, d)
        clear_count += clear
    assert 500 < clear_count < 3500


def test_car_body_is_left_at_the_last_pose_after_a_clear_sweep():
    world = World(P)
    world.set_layout(_layout(circles=[(8.0, 0.0, 1.0)]), walls=False)
    poses = np.array([[0.0, 0.0, 0.0], [0.1, 0.02, 0.05], [0.2, 0.05, 0.1]])
    assert world.first_collision(poses) == -1
    assert tuple(world.car_body.position) == (0.2, 0.05) and world.car_body.angle == 0.1
    hit = np.array([[6.0, 0.0, 0.0], [6.5, 0.0, 0.0], [6.9, 0.0, 0.0]])
    assert world.first_collision(hit) == 1  # front at 6.5 + 0.6 reaches the disc at 7.0
    assert tuple(world.car_body.position) == (6.5, 0.0)
