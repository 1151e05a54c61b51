"""Seed 002's focal vision: can colours at the pick-up place and the white reward card."""

import numpy as np
import pytest

from learning.cognitive_map.vision import (
    REWARD_WHITE_FRACTION,
    VisionError,
    colour_category,
    colour_fractions,
    sees_reward,
    white_fraction,
)
from sim.inputs import ShowCard

H, W = 60, 80
RED, GREEN = (204, 20, 15), (25, 166, 38)


def scene() -> np.ndarray:
    """Brownish table below, grey floor above, a blue and a purple box: nothing white, red or green."""
    img = np.empty((H, W, 3), np.uint8)
    img[:] = (125, 90, 60)
    img[:20] = (90, 90, 95)
    img[20:28, 2:18] = (60, 45, 120)
    img[20:28, 60:76] = (50, 60, 150)
    return img


def with_disc(img: np.ndarray, colour, centre=(30, 40), radius=6) -> np.ndarray:
    yy, xx = np.mgrid[:H, :W]
    out = img.copy()
    out[(yy - centre[0]) ** 2 + (xx - centre[1]) ** 2 <= radius**2] = colour
    return out


def with_card(img: np.ndarray, cover: float = 0.6) -> np.ndarray:
    """A white card over the central `cover` of the image's area."""
    side = np.sqrt(cover)
    h, w = round(H * side), round(W * side)
    out = img.copy()
    out[(H - h) // 2 : (H - h) // 2 + h, (W - w) // 2 : (W - w) // 2 + w] = 255
    return out


def test_red_disc_reads_red_and_green_disc_reads_green():
    assert colour_category(with_disc(scene(), RED)) == "red"
    assert colour_category(with_disc(scene(), GREEN)) == "green"


def test_shaded_can_colours_still_read():
    assert colour_category(with_disc(scene(), (120, 14, 10))) == "red"
    assert colour_category(with_disc(scene(), (15, 100, 25))) == "green"


def test_neither_colour_reads_none():
    assert colour_category(scene()) is None
    assert colour_fractions(scene()) == {"red": 0.0, "green": 0.0}
    skin = with_disc(scene(), (220, 170, 140))  # the person's hand is not a red can
    assert colour_category(skin) is None


def test_only_the_region_of_interest_counts():
    corner = with_disc(scene(), RED, centre=(5, 5), radius=5)
    assert colour_category(corner) is None
    assert colour_category(corner, region=(0.0, 0.3, 0.0, 0.3)) == "red"


def test_a_speck_below_the_threshold_is_not_an_object():
    speck = with_disc(scene(), RED, radius=1)  # 5 pixels of the 1200 in the central region
    assert colour_fractions(speck)["red"] < 0.02
    assert colour_category(speck) is None


def test_larger_colour_wins_when_both_are_seen():
    both = with_disc(with_disc(scene(), RED, centre=(30, 34), radius=5), GREEN, centre=(30, 46), radius=3)
    assert colour_category(both) == "red"


def test_white_fraction_of_a_card():
    assert white_fraction(scene()) == 0.0
    card = with_card(scene(), 0.6)
    assert white_fraction(card) == pytest.approx(0.6, abs=0.01)
    assert sees_reward(card) and not sees_reward(scene())
    assert white_fraction(card) > REWARD_WHITE_FRACTION > white_fraction(with_card(scene(), 0.2))


def test_white_needs_every_channel_bright():
    img = scene()
    img[:, :40] = (255, 255, 229)
    assert white_fraction(img) == 0.0
    img[:, :40] = (230, 230, 230)
    assert white_fraction(img) == 0.5


def test_bad_images_and_regions_are_refused():
    with pytest.raises(VisionError, match="RGB"):
        white_fraction(np.zeros((4, 4)))
    with pytest.raises(VisionError, match="region"):
        colour_category(scene(), region=(0.5, 0.2, 0.0, 1.0))


@pytest.mark.parametrize("colour", ["red", "green"])
def test_rendered_can_at_the_pick_up_place_and_the_card(camera_world, colour):
    other = {"red": "green", "green": "red"}[colour]
    storage = {"red": (0.70, 0.55), "green": (0.70, -0.55)}
    obs = camera_world.reset(
        "katana_pick_place", 0, placement={f"{colour}_can": (0.36, 0.0), f"{other}_can": storage[other]}
    )
    image = obs.images["pickup_camera"]
    assert colour_category(image) == colour and not sees_reward(image)
    empty = camera_world.reset("katana_pick_place", 0).images["pickup_camera"]
    assert colour_category(empty) is None

    for _ in range(11):  # the camera renders at 10 Hz
        obs = camera_world.step({}, [ShowCard("white")])
    assert sees_reward(obs.images["pickup_camera"]) and colour_category(obs.images["pickup_camera"]) is None
