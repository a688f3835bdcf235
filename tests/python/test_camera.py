"""mp.Camera: the pixel convention (top-left origin, y down, centres at +0.5), project and ray
inverse to each other in perspective and orthographic views, repr/to_dict/pickle rebuilding the
camera bit for bit, and bad cameras refused with the field named."""

import math
import pickle

import numpy as np
import pytest

import meshpipe as mp


def test_the_target_is_at_the_image_centre_and_the_convention_is_top_left_y_down():
    c = mp.Camera(eye=(0, 0, 5), target=(0, 0, 0), up=(0, 1, 0), fov_y=60, width=640, height=360)
    px, depth = c.project(np.array([[0.0, 0.0, 0.0], [-1.0, 1.0, 0.0], [1.0, -1.0, 0.0]]))
    assert px[0].tolist() == [320.0, 180.0] and depth[0] == 5.0
    assert px[1][0] < 320 and px[1][1] < 180  # world up-left -> image top-left
    assert px[2][0] > 320 and px[2][1] > 180
    # the top edge of the view: a point at the half field of view above the axis is at y = 0
    t = math.tan(math.radians(30))
    px, _ = c.project(np.array([[0.0, 5 * t, 0.0]]))
    assert abs(px[0][0] - 320) < 1e-9 and abs(px[0][1]) < 1e-9
    # the ray through the centre of the top-left pixel
    o, d = c.ray(0.5, 0.5)
    assert tuple(o) == (0.0, 0.0, 5.0) and abs(np.linalg.norm(list(d)) - 1) < 1e-12
    assert d[0] < 0 and d[1] > 0 and d[2] < 0


@pytest.mark.parametrize("ortho", [False, True])
def test_project_inverts_ray(ortho):
    rng = np.random.default_rng(3)
    c = mp.Camera(eye=(3.0, -2.0, 7.5), target=(0.2, 0.1, -0.3), up=(0.1, 0.2, 1.0), fov_y=38.0,
                  width=1920, height=1080, orthographic=ortho)
    for _ in range(200):
        x, y = rng.uniform(-100, 2020), rng.uniform(-100, 1180)  # (off-screen is allowed)
        o, d = c.ray(x, y)
        t = rng.uniform(0.5, 20)
        p = np.array([[o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]]])
        px, depth = c.project(p)
        assert abs(px[0][0] - x) < 1e-7 and abs(px[0][1] - y) < 1e-7
        assert depth[0] > 0


def test_orthographic_height_defaults_to_the_perspective_height_at_the_target():
    c = mp.Camera(eye=(0, 0, 10), target=(0, 0, 0), fov_y=90, width=100, height=100,
                  orthographic=True)
    px, _ = c.project(np.array([[0.0, 10.0, -50.0]]))  # tan(45) * 10 = 10: the top edge
    assert abs(px[0][1]) < 1e-9 and abs(px[0][0] - 50) < 1e-9
    c2 = mp.Camera(eye=(0, 0, 10), target=(0, 0, 0), width=100, height=100, orthographic=True,
                   ortho_height=4.0)
    px, _ = c2.project(np.array([[0.0, 2.0, 0.0]]))
    assert abs(px[0][1]) < 1e-9


def test_behind_the_eye_is_nan_with_a_negative_depth():
    c = mp.Camera(eye=(0, 0, 5), target=(0, 0, 0))
    px, depth = c.project(np.array([[0.0, 0.0, 10.0]]))
    assert math.isnan(px[0][0]) and depth[0] == -5.0


def test_repr_dict_and_pickle_rebuild_the_camera_bit_for_bit():
    c = mp.Camera(eye=(0.1 + 0.2, -1e-300, 12345.678901234567), target=(1 / 3, 2 / 3, -0.0),
                  up=(0.0, 0.0, 1.0), fov_y=33.333333333333336, width=1917, height=1073,
                  near=0.01, far=1e6, orthographic=False, ortho_height=0.0)
    r = repr(c)
    assert r.startswith("mp.Camera(eye=(0.30000000000000004, -1e-300, 12345.678901234567)")
    back = eval(r, {"mp": mp})
    assert back == c and repr(back) == r
    assert tuple(back.eye) == tuple(c.eye) and back.fov_y == c.fov_y
    assert mp.Camera.from_dict(c.to_dict()) == c
    assert pickle.loads(pickle.dumps(c)) == c
    with pytest.raises(ValueError, match="unknown field 'zoom'"):
        mp.Camera.from_dict({"zoom": 2})


def test_rotation_maps_camera_space_to_the_world():
    c = mp.Camera(eye=(1, 2, 3), target=(4, -1, 0.5), up=(0, 0, 1))
    w, x, y, z = c.rotation
    q = np.array([w, x, y, z])
    assert abs(np.linalg.norm(q) - 1) < 1e-12

    def rotate(v):
        u = np.array([x, y, z])
        return v + 2 * np.cross(u, np.cross(u, v) + w * v)

    assert np.allclose(rotate(np.array([0, 0, -1.0])), list(c.forward), atol=1e-12)
    assert np.allclose(rotate(np.array([0, 1.0, 0])), list(c.true_up), atol=1e-12)
    assert np.allclose(rotate(np.array([1.0, 0, 0])), list(c.right), atol=1e-12)
    assert tuple(c.position) == (1.0, 2.0, 3.0)


@pytest.mark.parametrize("kwargs, word", [
    (dict(eye=(0, 0, 0), target=(0, 0, 0)), "same point"),
    (dict(eye=(0, 0, 5), target=(0, 0, 0), up=(0, 0, 2)), "parallel"),
    (dict(up=(0, 0, 0)), "zero"),
    (dict(eye=(float("nan"), 0, 1)), "eye"),
    (dict(fov_y=0), "fov_y"),
    (dict(fov_y=180), "fov_y"),
    (dict(width=0), "width"),
    (dict(near=2, far=1), "far"),
    (dict(near=-1), "near"),
    (dict(ortho_height=-1), "ortho_height"),
])
def test_bad_cameras_are_refused_naming_the_field(kwargs, word):
    with pytest.raises(ValueError, match=word):
        mp.Camera(**kwargs)


def test_a_bad_field_assignment_is_refused_and_leaves_the_camera_as_it_was():
    c = mp.Camera(eye=(0, 0, 5))
    with pytest.raises(ValueError, match="parallel"):
        c.up = (0, 0, 1)
    assert tuple(c.up) == (0.0, 1.0, 0.0)
    c.width = 800
    assert c.width == 800
    with pytest.raises(ValueError):
        c.ray(float("nan"), 0)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        c.project(np.zeros((4, 2)))
