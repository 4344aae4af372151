"""OKS, VDS and the joint vector metric: known cases, pycocotools itself, and an independent brute force."""

import contextlib
import io
import logging
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from benchmark.metrics import evaluate, joint
from benchmark.metrics.errors import error_summary
from benchmark.metrics.oks import detection_boxes
from benchmark.metrics.vds import included_angle, vds
from benchmark.predictions import Prediction, PredictionError
from benchmark.tables import errors_line, metrics_table, table_csv, table_markdown, table_text
from pointer10k.groundtruth import ImageRecord, Meter, Pointer, load_coco
from pointer10k.protocol import STAT_KEYS

ALL_AREA_KEYS = ("AP", "AP50", "AP75", "AR", "AR50", "AR75")


def unit(degrees):
    return (math.cos(math.radians(degrees)), math.sin(math.radians(degrees)))


def random_case(seed, n_images=60, tied_scores=False):
    """Random meters (small, medium and large boxes), pointers and detections; some images without any."""
    rng = np.random.default_rng(seed)
    images, predictions, next_id = [], [], 1
    for image_id in range(1, n_images + 1):
        meters = []
        for _ in range(int(rng.integers(0, 3))):
            side = rng.choice([20.0, 60.0, 150.0]) * rng.uniform(0.8, 1.2)
            x, y = rng.uniform(0, 400, 2)
            pointers = []
            for _ in range(int(rng.integers(0, 4))):
                tip = (x + rng.uniform(0, side), y + rng.uniform(0, side))
                tail = tuple(np.subtract(tip, np.multiply(unit(rng.uniform(0, 360)), rng.uniform(3, 40))))
                pointers.append(Pointer(id=next_id, meter_id=next_id, tip=tip, tail=tail))
                for _ in range(int(rng.integers(0, 4))):
                    noisy_tip = tuple(np.add(tip, rng.normal(0, 0.12 * side, 2)))
                    angle = math.degrees(math.atan2(*np.subtract(tip, tail)[::-1])) + rng.normal(0, 15)
                    score = rng.integers(0, 4) / 4 if tied_scores else rng.uniform()
                    predictions.append(Prediction(image_id, noisy_tip, unit(angle), float(score)))
                next_id += 1
            meters.append(Meter(id=next_id, image_id=image_id, bbox=(x, y, side, side), pointers=tuple(pointers)))
            next_id += 1
        for _ in range(int(rng.integers(0, 3))):  # false alarms
            predictions.append(Prediction(image_id, tuple(rng.uniform(0, 500, 2)), unit(rng.uniform(0, 360)),
                                          float(rng.uniform())))
        images.append(ImageRecord(id=image_id, file_name=f"{image_id}.jpg", width=600, height=600,
                                  meters=tuple(meters)))
    return images, predictions


def two_meter_image():
    medium = Meter(id=1, image_id=7, bbox=(10, 10, 50, 50),
                   pointers=(Pointer(1, 1, (30, 20), (35, 40)), Pointer(2, 1, (50, 30), (35, 40))))
    large = Meter(id=2, image_id=7, bbox=(100, 100, 200, 150), pointers=(Pointer(3, 2, (250, 120), (200, 175)),))
    return [ImageRecord(id=7, file_name="7.jpg", width=400, height=300, meters=(medium, large))]


# --- known cases ---------------------------------------------------------------------------------


def test_perfect_predictions_score_one_everywhere():
    images, _ = random_case(1)
    truth = [(im.id, p) for im in images for p in im.pointers]
    predictions = [Prediction(i, p.tip, tuple(3.0 * np.array(p.direction)), 0.5 + 0.001 * k)
                   for k, (i, p) in enumerate(truth)]
    metrics = evaluate(images, predictions)
    for name in ("oks", "vds", "vector"):
        assert metrics[name] == {key: 1.0 for key in STAT_KEYS}
    errors = metrics["errors"]
    assert errors["tip_px_median"] == 0 and errors["angle_deg_median"] == pytest.approx(0, abs=1e-6)
    assert errors["angle_within_5deg"] == errors["recall_oks50"] == 1.0
    assert (metrics["n_images"], metrics["n_pointers"], metrics["n_predictions"]) == (60, len(truth), len(truth))
    assert metrics["protocol"] == "pointer10k-v1"


def test_reversed_directions_keep_oks_and_lose_vds():
    images = two_meter_image()
    predictions = [Prediction(7, p.tip, tuple(-np.array(p.direction)), 0.9) for p in images[0].pointers]
    metrics = evaluate(images, predictions)
    assert metrics["oks"]["AP"] == 1.0
    assert metrics["vds"]["AP"] == 0.0 and metrics["vector"]["AP"] == 0.0
    assert metrics["errors"]["angle_deg_median"] == pytest.approx(180)


def test_angles_wrap_around():
    assert math.degrees(included_angle(np.array(unit(359)), np.array(unit(1)))) == pytest.approx(2, abs=1e-9)
    assert math.degrees(included_angle(np.array(unit(90)), np.array(unit(-90)))) == pytest.approx(180)
    assert vds(np.array(unit(359)), np.array(unit(1))) == pytest.approx(vds(np.array(unit(0)), np.array(unit(2))))


def test_vds_at_13_5_degrees_is_one_half():
    assert vds(np.array(unit(13.5)), np.array(unit(0))) == pytest.approx(0.5, abs=0.01)
    assert vds(np.array(unit(8.7)), np.array(unit(0))) == pytest.approx(0.75, abs=0.01)
    assert vds(np.array([5.0, 0.0]), np.array([0.1, 0.0])) == 1.0  # length does not matter
    assert vds(np.array([1e308, 1e308]), np.array([10.0, 10.0])) == pytest.approx(1.0)  # nor overflow
    huge = np.array([-1.5e308, 1.5e308])  # its length overflows: it must still point at 135°, not collapse to 0
    assert math.degrees(included_angle(huge, np.array([1.0, 0.0]))) == pytest.approx(135)
    assert vds(huge, np.array([1.0, 0.0])) < 1e-6
    assert vds(np.array([1e-300, 0.0]), np.array(unit(13.5))) == pytest.approx(0.5, abs=0.01)


def test_only_the_top_20_detections_of_an_image_count():
    images = two_meter_image()
    right = images[0].pointers[0]
    wrong = [Prediction(7, (380.0, 290.0), (1.0, 0.0), 0.9) for _ in range(20)]
    metrics = evaluate(images, wrong + [Prediction(7, right.tip, right.direction, 0.1)])
    assert metrics["oks"]["AR"] == 0.0
    metrics = evaluate(images, wrong[:19] + [Prediction(7, right.tip, right.direction, 0.1)])
    assert metrics["oks"]["AR"] == pytest.approx(1 / 3)


def test_no_predictions_and_unknown_images():
    images = two_meter_image()
    metrics = evaluate(images, [])
    assert metrics["oks"]["AP"] == 0.0 and metrics["errors"]["tip_px_median"] is None
    assert metrics["errors"]["recall_oks50"] == 0.0
    with pytest.raises(PredictionError, match=r"record #0 \(image_id 8\): field 'image_id'"):
        evaluate(images, [Prediction(8, (1.0, 1.0), (1.0, 0.0), 0.5)])


@pytest.mark.parametrize("engine", ["joint", "cocoeval"])
def test_predictions_made_in_memory_are_checked_like_a_file(engine):
    """A zero direction would match every pointer at VDS 1, a NaN tip would match in pycocotools."""
    images = two_meter_image()
    right = images[0].meters[0].pointers[0]
    good = Prediction(7, right.tip, right.direction, 0.9)
    with pytest.raises(PredictionError, match=r"record #1 \(image_id 7\): field 'direction': zero vector"):
        evaluate(images, [good, Prediction(7, right.tip, (0.0, 0.0), 0.9)], engine=engine)
    with pytest.raises(PredictionError, match=r"record #0 \(image_id 7\): field 'tip'.*not finite"):
        evaluate(images, [Prediction(7, (float("nan"), 1.0), right.direction, 0.9)], engine=engine)


def test_error_summary_of_known_offsets():
    errors = error_summary(dt_tip=[[3.0, 4.0], [10.0, 10.0]], dt_direction=[unit(7), unit(-3)],
                           gt_tip=[[0.0, 0.0], [10.0, 10.0]], gt_direction=[unit(0), unit(0)],
                           gt_area=[100.0, 400.0], n_pointers=4)
    assert errors["tip_px_median"] == pytest.approx(2.5)
    assert errors["tip_rel_median"] == pytest.approx(0.25)
    assert errors["tip_px_mean"] == pytest.approx(2.5) and errors["tip_rel_mean"] == pytest.approx(0.25)
    assert errors["angle_deg_median"] == pytest.approx(5)
    assert errors["angle_within_5deg"] == 0.5 and errors["angle_within_10deg"] == 1.0
    assert errors["recall_oks50"] == 0.5


def test_degenerate_ground_truth_is_scored_and_warned(caplog):
    flat = Meter(id=1, image_id=1, bbox=(0, 0, 0, 0), pointers=(Pointer(1, 1, (5.0, 5.0), (5.0, 5.0)),))
    images = [ImageRecord(id=1, file_name="1.jpg", width=10, height=10, meters=(flat,))]
    metrics = evaluate(images, [Prediction(1, (5.0, 5.0), (0.0, 1.0), 0.5)])
    assert "tip = tail" in caplog.text and metrics["vds"]["AP"] == pytest.approx(1.0)
    assert metrics["errors"]["tip_px_median"] == 0 and metrics["errors"]["tip_rel_median"] is None


def test_detections_take_the_box_of_their_meter(caplog):
    images = two_meter_image()
    predictions = [Prediction(7, (30.0, 30.0), (1.0, 0.0), 0.5, meter_id=2),  # named meter wins
                   Prediction(7, (30.0, 30.0), (1.0, 0.0), 0.5),              # inside the medium box
                   Prediction(7, (390.0, 120.0), (1.0, 0.0), 0.5),            # nearest: the large box
                   Prediction(7, (30.0, 30.0), (1.0, 0.0), 0.5, meter_id=99)]  # unknown meter: geometry
    with caplog.at_level(logging.WARNING, logger="benchmark.metrics.oks"):
        boxes = detection_boxes(images, predictions)
    np.testing.assert_array_equal(boxes, [[100, 100, 200, 150], [10, 10, 50, 50], [100, 100, 200, 150],
                                          [10, 10, 50, 50]])
    assert "1 prediction(s) name a meter_id their image does not have (e.g. image 7, meter_id 99)" in caplog.text


# --- pycocotools itself --------------------------------------------------------------------------


def plain_coco_oks(images, predictions):
    """A plain pycocotools keypoint evaluation built by hand: tip keypoint, area = meter box area."""
    gt = {"images": [{"id": im.id, "width": im.width, "height": im.height} for im in images],
          "categories": [{"id": 1, "name": "meter", "keypoints": ["tip"], "skeleton": []}],
          "annotations": [{"id": p.id, "image_id": im.id, "category_id": 1, "keypoints": [*p.tip, 2],
                           "num_keypoints": 1, "area": m.bbox[2] * m.bbox[3], "bbox": list(m.bbox), "iscrowd": 0}
                          for im in images for m in im.meters for p in m.pointers]}
    boxes = {m.id: list(m.bbox) for im in images for m in im.meters}
    results = [{"image_id": p.image_id, "category_id": 1, "keypoints": [*p.tip, 1], "score": p.score,
                "bbox": boxes[p.meter_id]} for p in predictions]
    return pycocotools_tip_stats(gt, results)


def pycocotools_tip_stats(gt: dict, results: list[dict]) -> dict:
    """pycocotools' own keypoint evaluation of one-keypoint (tip) results, σ = 0.1, on a ground-truth dict."""
    with contextlib.redirect_stdout(io.StringIO()):
        coco_gt = COCO()
        coco_gt.dataset = gt
        coco_gt.createIndex()
        evaluator = COCOeval(coco_gt, coco_gt.loadRes(results), "keypoints")
        evaluator.params.kpt_oks_sigmas = np.array([0.1])
        evaluator.evaluate()
        evaluator.accumulate()
        evaluator.summarize()
    return dict(zip(STAT_KEYS, evaluator.stats))


@pytest.mark.parametrize("seed", [3, 4])
def test_oks_equals_plain_pycocotools(seed):
    images, predictions = random_case(seed)
    meter_of = {p.id: m.id for im in images for m in im.meters for p in m.pointers}
    first_meter = {im.id: im.meters[0].id for im in images if im.meters}
    # Name each detection's meter so the hand-made COCO results carry the same boxes.
    named = []
    for p in predictions:
        image = next(im for im in images if im.id == p.image_id)
        if not image.meters:
            continue
        nearest = min(image.pointers, key=lambda q: math.dist(q.tip, p.tip), default=None)
        named.append(Prediction(p.image_id, p.tip, p.direction, p.score,
                                meter_of[nearest.id] if nearest else first_meter[p.image_id]))
    expected = plain_coco_oks(images, named)
    got = evaluate(images, named)["oks"]
    for key in STAT_KEYS:
        assert got[key] == pytest.approx(expected[key], abs=1e-12), key


@pytest.mark.parametrize("ids", [(1, 2), (9, 4)])
def test_an_exact_tie_goes_where_pycocotools_on_the_file_sends_it(ids):
    """The first pointer of the file (meter 2) is listed before the second (meter 1); detection 1 is 10 px
    from both tips.

    COCOeval gives a tie to the later ground truth of the file, the second pointer; detection 2, 2 px from
    the first, then matches it at every threshold. Scored in meter order instead, or by annotation id where
    the ids fall along the file (9, 4), detection 1 would take the first pointer and leave detection 2 a
    false positive from OKS 0.55 on (AP 0.504, not 0.8505).
    """
    boxes = {1: [0, 0, 100, 100], 2: [200, 0, 100, 100]}
    file = {"images": [{"id": 1, "width": 400, "height": 400}],
            "meters": [{"id": k, "image_id": 1, "bbox": b} for k, b in boxes.items()],
            "annotations": [{"id": k, "image_id": 1, "meter_id": meter, "bbox": boxes[meter], "iscrowd": 0,
                             "keypoints": [100, tip_y, 2, 100, 70, 2, 100, 80, 2]}
                            for k, meter, tip_y in ((ids[0], 2, 40), (ids[1], 1, 60))]}
    predictions = [Prediction(1, (100.0, 50.0), (0.0, -1.0), 0.9, 1), Prediction(1, (100.0, 38.0), (0.0, -1.0), 0.8, 1)]
    raw = {**file, "categories": [{"id": 1, "name": "meter", "keypoints": ["tip"], "skeleton": []}],
           "annotations": [{**a, "category_id": 1, "keypoints": [*a["keypoints"][:2], 2], "num_keypoints": 1,
                            "area": 100 * 100} for a in file["annotations"]]}
    results = [{"image_id": 1, "category_id": 1, "keypoints": [*p.tip, 1], "score": p.score, "bbox": boxes[1]}
               for p in predictions]
    expected = pycocotools_tip_stats(raw, results)
    images = load_coco(file)
    assert [m.id for m in images[0].meters] == [1, 2]  # the records group pointers by meter
    for engine in ("joint", "cocoeval"):
        got = evaluate(images, predictions, engine=engine)["oks"]
        assert got["AP"] == pytest.approx(expected["AP"], abs=1e-12) == pytest.approx(0.8505, abs=1e-4)
        assert got["AR"] == pytest.approx(expected["AR"], abs=1e-12)


@pytest.mark.parametrize("seed,tied", [(5, False), (6, True), (7, True)])
def test_joint_pass_equals_three_cocoeval_runs(seed, tied):
    images, predictions = random_case(seed, tied_scores=tied)
    crowded = images[0].id  # one image over maxDets, with duplicated detections
    predictions += [Prediction(crowded, (float(k), 5.0), (1.0, 1.0), 0.25) for k in range(25)]
    predictions += predictions[:10]
    joint = evaluate(images, predictions)
    reference = evaluate(images, predictions, engine="cocoeval")
    assert joint == reference


def test_joint_pass_gives_the_same_in_small_chunks(monkeypatch):
    images, predictions = random_case(8, tied_scores=True)
    whole = evaluate(images, predictions)
    monkeypatch.setattr(joint, "_CHUNK_ELEMENTS", 300)
    assert joint._chunks(np.full(len(images), 4), np.full(len(images), 3), 10)[1:]  # really several chunks
    assert evaluate(images, predictions) == whole


# --- an independent brute-force implementation of COCO's matching and accumulation ---------------


AREA_RANGES = {"": (0, 1e10), "m": (32 ** 2, 96 ** 2), "l": (96 ** 2, 1e10)}


def brute_similarity(kind, pred, pointer, area):
    tip_error2 = (pred.tip[0] - pointer.tip[0]) ** 2 + (pred.tip[1] - pointer.tip[1]) ** 2
    oks = math.exp(-tip_error2 / (2 * area * (2 * 0.1) ** 2))
    a = math.degrees(math.atan2(pred.direction[1], pred.direction[0]))
    b = math.degrees(math.atan2(pointer.direction[1], pointer.direction[0]))
    theta = math.radians(abs((a - b + 180) % 360 - 180))
    vds_value = math.exp(-theta ** 2 / (2 * 0.2 ** 2))
    return {"oks": oks, "vds": vds_value, "vector": oks * vds_value}[kind]


def brute_force_stats(kind, images, predictions, boxes):
    """COCO keypoint AP/AR written out plainly: greedy matching per image, 101-point interpolated precision."""
    thresholds = [0.5 + 0.05 * k for k in range(10)]
    area_of = [b[2] * b[3] for b in boxes]
    stats = {}
    for suffix, (lo, hi) in AREA_RANGES.items():
        ap, ar = [], []
        for t in thresholds:
            scored, n_regular = [], 0
            for im in images:
                truth = [(p, m.bbox[2] * m.bbox[3]) for m in im.meters for p in m.pointers]
                ignored = [not (lo <= area <= hi) for _, area in truth]
                n_regular += ignored.count(False)
                mine = [k for k, p in enumerate(predictions) if p.image_id == im.id]
                mine = sorted(mine, key=lambda k: -predictions[k].score)[:20]
                taken = [False] * len(truth)
                for k in mine:
                    options = [(not ignored[g], brute_similarity(kind, predictions[k], p, area), g)
                               for g, (p, area) in enumerate(truth) if not taken[g]]
                    options = [o for o in options if o[1] >= t]
                    if options:
                        regular, _, g = max(options)
                        taken[g] = True
                        if regular:
                            scored.append((predictions[k].score, 1))
                    elif lo <= area_of[k] <= hi:
                        scored.append((predictions[k].score, 0))
            scored.sort(key=lambda s: -s[0])
            tp = np.cumsum([s[1] for s in scored])
            fp = np.cumsum([1 - s[1] for s in scored])
            recall = tp / n_regular
            precision = tp / (tp + fp)
            envelope = np.maximum.accumulate(precision[::-1])[::-1] if len(scored) else precision
            points = []
            for r in np.linspace(0, 1, 101):
                reached = np.nonzero(recall >= r)[0]
                points.append(envelope[reached[0]] if len(reached) else 0.0)
            ap.append(np.mean(points))
            ar.append(recall[-1] if len(scored) else 0.0)
        stats[f"AP{suffix}"], stats[f"AR{suffix}"] = np.mean(ap), np.mean(ar)
        if not suffix:
            stats["AP50"], stats["AP75"], stats["AR50"], stats["AR75"] = ap[0], ap[5], ar[0], ar[5]
    return stats


@pytest.mark.parametrize("seed", [11, 12, 13, 14, 15])
def test_all_three_metrics_equal_a_brute_force_coco_evaluation(seed):
    images, predictions = random_case(seed, n_images=40)
    metrics = evaluate(images, predictions)
    boxes = detection_boxes(images, predictions)
    for kind in ("oks", "vds", "vector"):
        expected = brute_force_stats(kind, images, predictions, boxes)
        for key in STAT_KEYS:
            assert metrics[kind][key] == pytest.approx(expected[key], abs=1e-9), (kind, key)


# --- tables --------------------------------------------------------------------------------------


def test_tables_have_paper_layout_and_three_decimals():
    images, predictions = random_case(2)
    table = metrics_table(evaluate(images, predictions))
    assert list(table.index) == ["OKS", "VDS", "Vector"] and list(table.columns) == list(STAT_KEYS)
    text, markdown, csv = table_text(table), table_markdown(table), table_csv(table)
    ap = f"{table.loc['VDS', 'AP']:.3f}"
    assert ap in text and f"| VDS | {ap} |" in markdown and f"\nVDS,{ap}," in csv
    assert csv.splitlines()[0] == "metric," + ",".join(STAT_KEYS)


def test_errors_line_says_n_a_for_undefined_values():
    line = errors_line(evaluate(two_meter_image(), [])["errors"])
    assert "tip error median n/a px" in line and line.endswith("recall 0.000\n")


grid = st.tuples(st.integers(0, 6), st.integers(0, 6)).map(lambda p: (float(p[0]), float(p[1])))
directions = st.sampled_from([(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (1.0, 1.0), (2.0, 0.0)])


@st.composite
def tie_heavy_cases(draw):
    """Tiny images on a coarse grid: equal similarities, equal scores and duplicate pointers are common."""
    images, predictions, next_id = [], [], 1
    for image_id in range(1, draw(st.integers(1, 4)) + 1):
        side = draw(st.sampled_from([4.0, 40.0, 120.0]))
        pointers = []
        for tip, direction in draw(st.lists(st.tuples(grid, directions), max_size=4)):
            pointers.append(Pointer(next_id, image_id, tip, (tip[0] - direction[0], tip[1] - direction[1])))
            next_id += 1
        images.append(ImageRecord(image_id, f"{image_id}.jpg", 10, 10,
                                  (Meter(image_id, image_id, (0.0, 0.0, side, side), tuple(pointers)),)))
        for tip, direction, score in draw(st.lists(st.tuples(grid, directions, st.sampled_from([0.2, 0.5, 0.9])),
                                                   max_size=23)):
            predictions.append(Prediction(image_id, tip, direction, score))
    return images, predictions


@settings(max_examples=60, deadline=None, derandomize=True)
@given(tie_heavy_cases())
def test_joint_pass_breaks_ties_like_cocoeval(case):
    images, predictions = case
    assert evaluate(images, predictions) == evaluate(images, predictions, engine="cocoeval")


def test_a_tip_far_beyond_float_squares_scores_as_a_miss_without_warnings():
    """(1e300 px)² overflows to inf: OKS exp(-inf) is 0, the right value, and no RuntimeWarning reaches the user."""
    images, _ = random_case(9, n_images=4)
    far = [Prediction(im.id, (1e300, -1e300), (1.0, 0.0), 0.9) for im in images]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        got = evaluate(images, far)
    assert got["oks"]["AP"] == 0.0 and got["errors"]["recall_oks50"] == 0.0
