"""baker.environments.lights: compact lights split off an environment, power conserved, none from soft skies."""

from __future__ import annotations

import numpy as np
import pytest

from baker.environments import equirect
from baker.environments.lights import Light, split_environment

H = 128


def sun_sky(direction, radius_deg, sun_radiance, sky=(0.2, 0.3, 0.5), height=H):
    """A constant sky plus a disc of constant radiance: the sun's exact power is known."""
    d = equirect.pixel_directions(height)
    env = np.tile(np.float32(sky), (height, 2 * height, 1))
    direction = np.asarray(direction, float) / np.linalg.norm(direction)
    disc = d @ direction > np.cos(np.radians(radius_deg))
    env[disc] += np.float32(sun_radiance)
    return env, disc


def power(radiance):
    omega = equirect.exact_pixel_solid_angles(*radiance.shape[:2])
    return np.einsum("hwc,hw->c", radiance.astype(np.float64), omega)


def test_a_sun_is_found_where_it_is_with_its_power_and_size():
    direction = np.array([0.3, 0.6, -0.5]) / np.linalg.norm([0.3, 0.6, -0.5])
    env, disc = sun_sky(direction, 4.0, (500.0, 450.0, 400.0))
    split = split_environment(env)
    assert len(split.lights) == 1
    light = split.lights[0]
    omega = equirect.exact_pixel_solid_angles(H)
    exact = np.array([500.0, 450.0, 400.0]) * omega[disc].sum()
    np.testing.assert_allclose(light.power, exact, rtol=1e-4)   # the sky under it stays residual
    assert np.degrees(np.arccos(np.dot(light.direction, direction))) < 0.5
    assert 3.0 < np.degrees(light.angular_radius) < 5.0
    np.testing.assert_allclose(split.residual, np.tile(np.float32([0.2, 0.3, 0.5]), (H, 2 * H, 1)),
                               atol=1e-4)
    assert light.fraction == pytest.approx(
        (exact @ [0.2126, 0.7152, 0.0722]) / (power(env) @ [0.2126, 0.7152, 0.0722]), rel=1e-6)


def test_power_is_conserved_on_a_busy_environment(rng):
    env = rng.gamma(0.5, 1.0, (H, 2 * H, 3)).astype(np.float32)
    for k, d in enumerate(([0, 1, 0.2], [1, 0.1, 0], [-0.5, 0.3, 0.8])):
        env += sun_sky(d, 2.0 + k, 200.0 * (k + 1), sky=(0, 0, 0))[0]
    split = split_environment(env, max_lights=4)
    assert len(split.lights) == 3
    total = power(split.residual) + sum(np.array(light.power) for light in split.lights)
    np.testing.assert_allclose(total, power(env), rtol=1e-6)
    np.testing.assert_allclose(split.total_power, power(env), rtol=1e-12)
    fractions = [light.fraction for light in split.lights]
    assert fractions == sorted(fractions, reverse=True)                       # brightest first
    assert np.all(split.residual >= 0)


def test_at_most_max_lights_and_zero_turns_it_off():
    env = sum(sun_sky(d, 2.0, 300.0, sky=(0.1, 0.1, 0.1) if i == 0 else (0, 0, 0))[0]
              for i, d in enumerate(([0, 1, 0.2], [1, 0.1, 0], [-0.5, 0.3, 0.8])))
    assert len(split_environment(env, max_lights=2).lights) == 2
    off = split_environment(env, max_lights=0)
    assert off.lights == [] and np.array_equal(off.residual, env)


def test_a_sun_across_the_seam_is_one_light():
    env, _ = sun_sky([0.0, 0.2, 1.0], 5.0, 300.0)     # +Z is u = 0.5; the seam is −Z
    env = np.roll(env, H, axis=1)                        # now the sun straddles u = 0 / 1
    split = split_environment(env)
    assert len(split.lights) == 1
    d = np.array([0.0, 0.2, -1.0]) / np.linalg.norm([0.0, 0.2, -1.0])
    assert np.degrees(np.arccos(np.dot(split.lights[0].direction, d))) < 0.5


@pytest.mark.parametrize("env", [np.ones((H, 2 * H, 3), np.float32),                 # white furnace
                                 np.zeros((H, 2 * H, 3), np.float32),                # black
                                 None])                                              # overcast
def test_soft_or_empty_environments_give_no_light(env):
    if env is None:
        d = equirect.pixel_directions(H)
        env = np.repeat((1.0 + 2.0 * np.maximum(d[..., 1:2], 0.0)).astype(np.float32), 3, axis=2)
    split = split_environment(env)
    assert split.lights == []
    assert np.array_equal(split.residual, env)
    assert "no compact light" in split.report()[0]


def test_a_wide_bright_region_stays_image_based():
    env, _ = sun_sky([0, 1, 0], 40.0, 100.0)             # a huge bright window: soft light
    assert split_environment(env).lights == []


def test_light_round_trips_and_rotates_with_the_environment():
    light = Light(direction=(0.0, 0.0, 1.0), power=(1.0, 2.0, 3.0), angular_radius=0.01,
                  fraction=0.5, solid_angle=1e-4)
    assert Light.from_dict(light.as_dict()) == light
    # the environment rotated by α shows at world direction R_y(α) d what the map has at d
    np.testing.assert_allclose(light.world_direction(np.pi / 2), [1.0, 0.0, 0.0], atol=1e-12)
    env, _ = sun_sky([0.0, 0.3, 1.0], 3.0, 300.0)
    rotated = equirect.rotate_environment(env, np.pi / 2)
    moved = split_environment(rotated).lights[0].direction
    want = split_environment(env).lights[0].world_direction(np.pi / 2)
    assert np.degrees(np.arccos(np.clip(np.dot(moved, want), -1, 1))) < 1.0


def test_lights_file_round_trip_and_refusals(tmp_path):
    from baker.common.errors import UserError
    from baker.environments.lights import lights_document, read_lights, write_lights

    env, _ = sun_sky([0.2, 0.7, 0.3], 3.0, 300.0)
    split = split_environment(env)
    doc = lights_document(split, "ab" * 32, 4)
    np.testing.assert_allclose(np.add(doc["lights_power"], power(split.residual)), doc["total_power"], rtol=1e-6)
    write_lights(tmp_path / "l.json", doc)
    assert read_lights(tmp_path / "l.json") == split.lights
    (tmp_path / "bad.json").write_text('{"version": 1, "kind": "vismap lights", "lights": [{"direction": [0, 1, 0], '
                                       '"power": [-1, 0, 0], "angular_radius": 0.1, "fraction": 0.5}]}')
    (tmp_path / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    for name in ("bad.json", "deep.json", "missing.json"):
        with pytest.raises(UserError, match=name):
            read_lights(tmp_path / name)
