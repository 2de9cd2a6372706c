"""Where each vehicle's wheels and hitch are, in the vehicle's own frame.

One definition for the meshes (:mod:`render.vehicles` draws the tyres here) and for
riding the terrain (:mod:`scenes.field` rests each vehicle on three contact points: the
two wheels of its rigid axle and the pivot of the other — a tractor's oscillating front
axle, a combine's steering rear axle, the cart's hitch eye on the tractor's drawbar).
Dimensions the specs do not carry are chosen to look right from the IPM camera; each
constant says so. Frames as in docs/design.md: x forward, y left, z up; the combine and
tractor frames sit at the GNSS antenna projected to the ground (z = 0 is the ground), the
cart frame at its inner floor (the ground is at z = −``floor_height_m``).
"""

from __future__ import annotations

import numpy as np

from scenes.specs import CartSpec, CombineSpec, TractorSpec

#: The cart's rim lip sticks out this far beyond the outer wall, m (chosen).
RIM_LIP_OUT_M = 0.05
#: Walls thinner than this are drawn this thick so the cart stays a closed solid, m (chosen).
MIN_WALL_M = 0.01
#: Clearance between the outer wall and the (outboard) cart wheels, m (chosen).
CART_WHEEL_GAP_M = 0.05
#: Height of the hitch eye (tractor drawbar) above the ground, m (chosen).
HITCH_EYE_HEIGHT_M = 0.55


def cart_wall_m(cart: CartSpec) -> float:
    """The wall thickness the cart is built with, m (at least :data:`MIN_WALL_M`)."""
    return max(cart.wall_thickness_m, MIN_WALL_M)


def cart_wheel_centres(cart: CartSpec) -> np.ndarray:
    """(2, 3) float64 cart-frame centres of the two outboard wheels (right, left), m: one
    axle line at x = 0, tyres touching the ground at z = −``floor_height_m``."""
    y = (
        0.5 * cart.width_m
        + cart_wall_m(cart)
        + RIM_LIP_OUT_M
        + CART_WHEEL_GAP_M
        + 0.5 * cart.wheel_width_m
    )
    z = -cart.floor_height_m + 0.5 * cart.wheel_diameter_m
    return np.array([[0.0, -y, z], [0.0, y, z]])


def cart_hitch_eye(cart: CartSpec) -> np.ndarray:
    """(3,) float64 cart-frame hitch eye, m: ``hitch_length_m`` ahead of the front wall,
    :data:`HITCH_EYE_HEIGHT_M` above the ground."""
    front = 0.5 * cart.length_m + cart_wall_m(cart)
    return np.array([front + cart.hitch_length_m, 0.0, HITCH_EYE_HEIGHT_M - cart.floor_height_m])


def combine_wheels(combine: CombineSpec) -> list[tuple[np.ndarray, float, float]]:
    """The combine's four tyres as (centre (3,) m, diameter m, width m): the drive axle
    under the antenna (x = 0), the steering axle at x = −0.62 L (chosen proportions)."""
    L, W, H = combine.length_m, combine.width_m, combine.height_m
    d_front, w_front = 0.48 * H, 0.8
    d_rear, w_rear = 0.3 * H, 0.55
    front = [
        (np.array([0.0, s * (0.5 * W - 0.5 * w_front), 0.5 * d_front]), d_front, w_front)
        for s in (-1.0, 1.0)
    ]
    rear = [
        (np.array([-0.62 * L, s * (0.5 * W - 0.5 * w_rear), 0.5 * d_rear]), d_rear, w_rear)
        for s in (-1.0, 1.0)
    ]
    return front + rear


def tractor_wheels(tractor: TractorSpec) -> list[tuple[np.ndarray, float, float]]:
    """The tractor's four tyres as (centre (3,) m, diameter m, width m): the rear axle
    under the antenna (x = 0), the front axle at x = 0.5 L (chosen after an 8R)."""
    L, W, H = tractor.length_m, tractor.width_m, tractor.height_m
    d_rear, w_rear = 0.6 * H, 0.65
    d_front, w_front = 0.42 * H, 0.5
    rear = [
        (np.array([0.0, s * (0.5 * W - 0.5 * w_rear), 0.5 * d_rear]), d_rear, w_rear)
        for s in (-1.0, 1.0)
    ]
    front = [
        (np.array([0.5 * L, s * (0.5 * W - 0.6 * w_front), 0.5 * d_front]), d_front, w_front)
        for s in (-1.0, 1.0)
    ]
    return rear + front


def _ground_contacts(wheels: list[tuple[np.ndarray, float, float]]) -> np.ndarray:
    """(3, 3) contact points of a rigid axle (the first two tyres) and the pivot of the
    other (the midpoint under the last two), z = 0."""
    (c0, _, _), (c1, _, _), (c2, _, _), (c3, _, _) = wheels
    pts = np.array([c0, c1, 0.5 * (c2 + c3)], dtype=np.float64)
    pts[:, 2] = 0.0
    return pts


def combine_contacts(combine: CombineSpec) -> np.ndarray:
    """(3, 3) combine-frame ground contacts, m: the drive axle's two tyres and the steering
    axle's pivot (the rear axle oscillates about its centre)."""
    return _ground_contacts(combine_wheels(combine))


def tractor_contacts(tractor: TractorSpec) -> np.ndarray:
    """(3, 3) tractor-frame ground contacts, m: the rear axle's two tyres and the
    oscillating front axle's pivot."""
    return _ground_contacts(tractor_wheels(tractor))


def cart_contacts(cart: CartSpec) -> np.ndarray:
    """(2, 3) cart-frame ground contacts of the two wheels, m (the third support is the
    hitch eye, :func:`cart_hitch_eye`)."""
    pts = cart_wheel_centres(cart)
    pts[:, 2] = -cart.floor_height_m
    return pts
