"""Label maps, cell rewards and the labelling rules (dmirl.terrain.labels)."""

import json
from importlib import resources

import numpy as np
import pytest
from PIL import Image

from dmirl.terrain import labels as L


def test_cell_rewards_equal_loop_over_cells():
    rng = np.random.default_rng(0)
    lab = rng.integers(0, 5, size=(50, 75))
    got = L.cell_rewards(lab, 25)
    want = []
    for r in range(2):
        for c in range(3):
            block = lab[r * 25:(r + 1) * 25, c * 25:(c + 1) * 25]
            want.append(np.mean([[10, 1, 0, -5, -10][v] for v in block.ravel()]))
    np.testing.assert_allclose(got, want)


def test_class_fractions_rows_sum_to_one_and_count_pixels():
    lab = np.full((4, 4), L.GRASS)
    lab[:2, :2] = L.TREE
    lab[0, 2] = L.ROAD
    fr = L.cell_class_fractions(lab, 2)
    np.testing.assert_allclose(fr.sum(1), 1)
    assert fr[0, L.TREE] == 1 and fr[1, L.ROAD] == 0.25 and fr[1, L.GRASS] == 0.75


def test_cell_rewards_reject_shape_not_multiple_of_cell():
    with pytest.raises(ValueError, match="multiple of cell=25"):
        L.cell_rewards(np.zeros((30, 50), int), 25)


def test_palette_png_roundtrip(tmp_path):
    lab = np.random.default_rng(1).integers(0, 5, size=(20, 30))
    L.write_label_png(tmp_path / "l.png", lab)
    assert Image.open(tmp_path / "l.png").mode == "P"
    np.testing.assert_array_equal(L.read_label_png(tmp_path / "l.png"), lab)


def test_rgb_label_png_is_read_by_colour(tmp_path):
    lab = np.random.default_rng(2).integers(0, 5, size=(10, 12))
    Image.fromarray(L.PALETTE[lab]).save(tmp_path / "rgb.png")
    np.testing.assert_array_equal(L.read_label_png(tmp_path / "rgb.png"), lab)


def test_unknown_palette_colour_is_named_with_a_pixel():
    rgb = L.PALETTE[np.zeros((3, 3), int)].copy()
    rgb[1, 2] = (1, 2, 3)
    with pytest.raises(ValueError, match=r"\(1, 2, 3\) e.g. at row 1, col 2"):
        L.labels_from_rgb(rgb)


def test_polygon_mask_of_a_rectangle_counts_its_pixels():
    m = L.polygon_mask((20, 20), [(2, 3), (11, 3), (11, 8), (2, 8)])
    assert m.sum() == 10 * 6 and m[3, 2] and m[8, 11] and not m[9, 5]


def test_crown_mask_is_the_inscribed_ellipse_minus_open_ground():
    open_ground = np.zeros((100, 100), bool)
    m = L.crown_mask((100, 100), [[10, 20, 49, 79]], open_ground)  # 40 x 60 box
    assert abs(m.sum() - np.pi * 20 * 30) < 0.03 * np.pi * 20 * 30
    assert not m[20, 10] and m[50, 30]  # box corner out, centre in
    open_ground[:, 30:] = True
    m2 = L.crown_mask((100, 100), [[10, 20, 49, 79]], open_ground)
    assert not m2[:, 30:].any() and m2[50, 20]


def test_shadow_touching_a_tree_goes_to_the_tree_else_to_the_nearest_sunlit_class():
    lab = np.full((10, 20), L.GRASS)
    lab[:, 15:] = L.DIRT
    lab[0:3, 0:3] = L.TREE
    shadow = np.zeros_like(lab, bool)
    shadow[3:6, 0:3] = True  # touches the tree
    shadow[7:9, 12:14] = True  # isolated, nearer to grass (col 11) than to dirt (col 15)
    shadow[7:9, 16:18] = True  # isolated, inside dirt
    out = L.assign_shadows(lab, shadow, fixed=np.zeros_like(shadow), casters=lab == L.TREE,
                           caster_class=L.TREE)
    assert (out[3:6, 0:3] == L.TREE).all()
    assert (out[7:9, 12:14] == L.GRASS).all() and (out[7:9, 16:18] == L.DIRT).all()
    assert (lab[3:6, 0:3] == L.GRASS).all()  # argument untouched


def test_label_image_applies_road_box_and_deadwood_rules():
    img = np.zeros((60, 60, 3), np.uint8)
    img[:] = (120, 170, 60)  # lime-green grass
    img[30:33, 5:25] = (230, 230, 230)  # a bright achromatic log
    img[5:25, 35:55] = (90, 110, 80)  # a dark olive crown
    lab = L.label_image(img, tree_boxes=[[35, 5, 54, 24]], road_polygons=[[(0, 45), (59, 45), (59, 55), (0, 55)]])
    assert (lab[46:55, :] == L.ROAD).all()
    assert (lab[31, 6:24] == L.DIRT).all()
    assert lab[15, 45] == L.TREE and lab[5, 35] != L.TREE  # ellipse, not the box corner
    assert lab[10, 10] == L.GRASS


@pytest.mark.parametrize("name, road", [("yell-road", (0.05, 0.10)), ("yell-meadow", (0.0, 0.0))])
def test_shipped_label_maps_have_five_classes_and_plausible_mix(name, road):
    with resources.files("dmirl.terrain").joinpath(f"data/{name}_labels.png").open("rb") as f:
        lab = L.read_label_png(f)
    assert lab.shape == (750, 1125)
    frac = np.bincount(lab.ravel(), minlength=5) / lab.size
    assert road[0] <= frac[L.ROAD] <= road[1]
    assert frac[L.TREE] > 0.2 and frac[L.GRASS] > 0.1 and frac[L.DIRT] > 0.005


def test_shipped_road_label_map_is_what_the_rules_make():
    data = resources.files("dmirl.terrain").joinpath("data")
    spec = json.loads(data.joinpath("annotations/yell-road.json").read_text())
    dx, dy = spec["crop"]["x"], spec["crop"]["y"]
    with data.joinpath("yell-road.png").open("rb") as f:
        img = np.asarray(Image.open(f).convert("RGB"))
    with data.joinpath(f"annotations/{spec['voc_xml']}").open("rb") as f:
        boxes = L.load_voc_boxes(f) - [dx, dy, dx, dy]
    lab = L.label_image(img, tree_boxes=boxes,
                        road_polygons=[[(x - dx, y - dy) for x, y in p] for p in spec["road_polygons"]],
                        thresholds=spec["thresholds"])
    with data.joinpath("yell-road_labels.png").open("rb") as f:
        np.testing.assert_array_equal(lab, L.read_label_png(f))
