"""A tum: folder's camera (issue 23, item 5): --calib / --fx --fy --cx --cy [--dist] for any folder,
the freiburg factory calibration by default, and lens distortion undone in the reader."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from cli_assertions import one_line_error, parse_error

from pairvo.core.errors import ConfigError, InputError
from pairvo.core.geometry import make_pose
from pairvo.core.trajectory_io import Trajectory, write_tum
from pairvo.pipelines.readers import TumReader, open_input, read_calibration, read_camera_matrix
from pairvo.pipelines.readers.tum import TUM_DEFAULT_DISTORTION, TUM_DEFAULT_INTRINSICS

T0 = 1305031102.0
FR1_K = np.array([[517.3, 0, 318.6], [0, 516.5, 255.3], [0, 0, 1.0]])
FR1_DIST = np.array(TUM_DEFAULT_DISTORTION["freiburg1"])
#: grid lines every this many pixels of the pinhole (undistorted) image, drawn this sharp
GRID_STEP, GRID_SIGMA = 40.0, 1.2


def write_tum_folder(root: Path, images: list[np.ndarray]) -> Path:
    """A TUM layout of ``images`` at 30 Hz: ``rgb/``, ``rgb.txt`` and a ``groundtruth.txt``."""
    (root / "rgb").mkdir(parents=True)
    lines, stamps = ["# timestamp filename"], T0 + np.arange(len(images)) / 30
    for t, img in zip(stamps, images, strict=True):
        name = f"rgb/{t:.6f}.png"
        cv2.imwrite(str(root / name), img)
        lines.append(f"{t:.6f} {name}")
    (root / "rgb.txt").write_text("\n".join(lines) + "\n")
    poses = make_pose(np.repeat(np.eye(3)[None], len(images), 0), np.outer(np.arange(len(images)), [0.05, 0, 0]))
    write_tum(root / "groundtruth.txt", Trajectory(poses, stamps))
    return root


def grid(normalized_x: np.ndarray, normalized_y: np.ndarray, focal: float) -> np.ndarray:
    """A smooth grid of straight lines in the pinhole image, at the normalized camera coordinates
    given (float32, 0..255): a line where ``focal * x`` (or ``y``) is a multiple of GRID_STEP."""

    def lines(c: np.ndarray) -> np.ndarray:
        d = np.abs((focal * c + GRID_STEP / 2) % GRID_STEP - GRID_STEP / 2)  # px to the nearest line
        return np.exp(-0.5 * (d / GRID_SIGMA) ** 2)

    return (30 + 200 * np.maximum(lines(normalized_x), lines(normalized_y))).astype(np.float32)


def distort(x: np.ndarray, y: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's radial-tangential model (k1 k2 p1 p2 k3) on normalized coordinates."""
    k1, k2, p1, p2, k3 = (*dist, 0.0)[:5]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    return x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x), y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y


def distorted_grid(K: np.ndarray, dist: np.ndarray, size=(640, 480)) -> np.ndarray:
    """What a lens with ``K``, ``dist`` sees of :func:`grid`: each pixel's ray found by inverting
    :func:`distort` (fixed-point iteration, checked converged): independent of the reader's cv2 maps."""
    w, h = size
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    xd, yd = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
    x, y = xd.copy(), yd.copy()
    for _ in range(40):
        fx, fy = distort(x, y, dist)
        x, y = x + (xd - fx), y + (yd - fy)
    fx, fy = distort(x, y, dist)
    assert max(np.abs(fx - xd).max(), np.abs(fy - yd).max()) * K[0, 0] < 1e-3  # converged to 0.001 px
    return np.clip(grid(x, y, K[0, 0]), 0, 255).round().astype(np.uint8)


def pinhole_grid(fx: float, fy: float, cx: float, cy: float, focal: float, size=(640, 480)) -> np.ndarray:
    """:func:`grid` as a pinhole camera ``fx fy cx cy`` sees it (the undistorted reference)."""
    w, h = size
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    return grid((u - cx) / fx, (v - cy) / fy, focal)


@pytest.fixture(scope="module")
def fr1_frame() -> np.ndarray:
    return distorted_grid(FR1_K, FR1_DIST)


def plain_folder(root: Path, n: int = 3, size=(64, 48)) -> Path:
    rng = np.random.default_rng(1)
    return write_tum_folder(root, [rng.integers(0, 255, size[::-1], np.uint8) for _ in range(n)])


# ------------------------------------------------------------------------------------- undistortion


def test_freiburg1_frames_are_undistorted_by_default_and_match_the_pinhole_reference(tmp_path, fr1_frame):
    root = write_tum_folder(tmp_path / "rgbd_dataset_freiburg1_desk", [fr1_frame, fr1_frame])
    reader = open_input(f"tum:{root}")
    k = reader.intrinsics
    assert (k.width, k.height) == (640, 480)
    # the undistorted image's camera: getOptimalNewCameraMatrix(alpha=0) of the factory values
    assert (k.fx, k.fy, k.cx, k.cy) == pytest.approx((546.8, 543.1, 320.1, 251.9), abs=0.05)
    assert "freiburg1 factory calibration" in reader.intrinsics_from
    assert "k1 k2 p1 p2 k3 = 0.2624 -0.9531 -0.0054 0.0026 1.1633 undone" in reader.intrinsics_from
    out = reader.read_sized_image(1).astype(np.float32)
    reference = pinhole_grid(k.fx, k.fy, k.cx, k.cy, FR1_K[0, 0])
    inner = (slice(4, -4), slice(4, -4))  # remap's bilinear edge pixels aside
    err = np.abs(out - reference)[inner]
    raw_err = np.abs(cv2.resize(fr1_frame, (640, 480)).astype(np.float32) - reference)[inner]
    assert err.mean() < 2.0 and np.percentile(err, 99) < 25, (err.mean(), np.percentile(err, 99))
    assert raw_err.mean() > 5 * err.mean()  # the distortion is there to undo: the raw frame is far off
    # the lines come out straight: along a vertical grid line the image stays bright
    col = int(round(k.cx + GRID_STEP * 6 * k.fx / FR1_K[0, 0]))  # the 6th line right of the centre
    assert out[20:-20, col].min() > 150, out[20:-20, col].min()
    assert np.array_equal(reader.read_image(1), reader.read_image(1))  # deterministic, cached maps


def test_user_distortion_is_undone_and_a_user_camera_without_one_means_none(tmp_path, fr1_frame):
    root = write_tum_folder(tmp_path / "handheld", [fr1_frame, fr1_frame])
    with_dist = open_input(f"tum:{root}", fx=517.3, fy=516.5, cx=318.6, cy=255.3, dist=tuple(FR1_DIST))
    k = with_dist.intrinsics
    reference = pinhole_grid(k.fx, k.fy, k.cx, k.cy, FR1_K[0, 0])
    assert np.abs(with_dist.read_image(0).astype(np.float32) - reference)[4:-4, 4:-4].mean() < 2.0
    assert with_dist.intrinsics_from.startswith("--fx/--fy/--cx/--cy/--dist; lens distortion")
    plain = open_input(f"tum:{root}", fx=517.3, fy=516.5, cx=318.6, cy=255.3)
    assert np.array_equal(plain.read_image(0), fr1_frame)  # no distortion given: frames as they are
    assert plain.intrinsics.fx == 517.3 and plain.intrinsics_from == "--fx/--fy/--cx/--cy; no lens distortion"


# ------------------------------------------------------------------------------------ which camera


def test_a_folder_without_a_freiburg_name_takes_the_options(tmp_path):
    root = plain_folder(tmp_path / "my_room")
    with pytest.raises(InputError, match=r"my_room: no intrinsics: pass --calib FILE or --fx --fy --cx --cy"):
        open_input(f"tum:{root}")
    r = open_input(f"tum:{root}", fx=60, fy=61, cx=32, cy=24)
    k = r.intrinsics
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (60, 61, 32, 24, 64, 48)
    assert len(r) == 3 and r.poses is not None


def test_a_user_camera_overrides_the_freiburg_factory_values(tmp_path):
    root = plain_folder(tmp_path / "rgbd_dataset_freiburg2_desk")
    assert "freiburg2 factory calibration" in open_input(f"tum:{root}").intrinsics_from
    r = open_input(f"tum:{root}", fx=60, fy=61, cx=32, cy=24)
    assert (r.intrinsics.fx, r.intrinsics.cx) == (60, 32)
    assert r.intrinsics_from == "--fx/--fy/--cx/--cy; no lens distortion"  # the factory distortion is not kept
    calib = tmp_path / "cam.txt"
    calib.write_text("# fx fy cx cy k1 k2 p1 p2\n60 61 32 24 0 0 0 0\n")
    r = open_input(f"tum:{root}", calib=calib)
    assert r.intrinsics.fy == 61 and r.intrinsics_from == f"{calib}; no lens distortion"


@pytest.mark.parametrize(
    "text, K, dist",
    [
        ("517.3 516.5 318.6 255.3 0.2624 -0.9531 -0.0054 0.0026 1.1633\n", FR1_K, FR1_DIST),
        ("517.3 516.5 318.6 255.3 0.2624 -0.9531 -0.0054 0.0026\n", FR1_K, FR1_DIST[:4]),
        ("517.3,516.5,318.6,255.3\n", FR1_K, []),
        ("517.3 0 318.6 0 516.5 255.3 0 0 1\n", FR1_K, []),  # nine numbers ending 0 0 1: a 3x3 K
    ],
)
def test_calibration_file_forms(tmp_path, text, K, dist):
    calib = tmp_path / "camera.txt"
    calib.write_text(text)
    cal = read_calibration(calib)
    np.testing.assert_array_equal(cal.K, K)
    np.testing.assert_array_equal(cal.distortion, dist)
    assert cal.origin == str(calib)


def test_camera_txt_in_the_folder_may_carry_distortion(tmp_path, fr1_frame):
    root = write_tum_folder(tmp_path / "scan", [fr1_frame])
    (root / "camera.txt").write_text(" ".join(f"{v:g}" for v in (*TUM_DEFAULT_INTRINSICS["freiburg1"], *FR1_DIST)))
    reader = TumReader(root)
    assert reader.intrinsics.fx == pytest.approx(546.8, abs=0.05)
    assert reader.intrinsics_from.startswith(f"{root / 'camera.txt'}; lens distortion k1 k2 p1 p2 k3")


# ------------------------------------------------------------------------------------------ refusals


@pytest.mark.parametrize(
    "text, needle",
    [
        ("517.3 516.5 318.6 255.3 0.26 -0.95 x 0.002\n", "cam.txt:1: not a calibration row ('x' is not a number)"),
        ("517.3 516.5 318.6 255.3 0.26 -0.95 0.001\n", "cam.txt:1: expected a KITTI 'P0:' line"),
        ("517.3 516.5 318.6 255.3 0.26 -0.95 0.001\n", "'fx fy cx cy k1 k2 p1 p2 [k3]' on one line, got 7 numbers"),
        ("# cam\n517.3 516.5 318.6 255.3 0.26 nan 0 0\n", "cam.txt:2: non-finite value (NaN or inf)"),
        ("500000 516.5 318.6 255.3 0 0 0 0\n", "cam.txt: focal length fx=500000 px gives a field of view"),
        ("517.3 516.5 900 255.3\n", "cam.txt: principal point"),
    ],
)
def test_a_bad_calibration_file_is_one_line(tmp_path, capsys, text, needle):
    from pairvo.pipelines.infer import cli

    root = plain_folder(tmp_path / "room", size=(640, 480))
    calib = tmp_path / "cam.txt"
    calib.write_text(text)
    rc = cli(["--input", f"tum:{root}", "--calib", str(calib), "--out", str(tmp_path / "t.txt"), "--no-progress"])
    one_line_error(capsys, rc, needle)


@pytest.mark.parametrize(
    "value, reason",
    [
        ("0.1,0.2,0.3", "expected 4 or 5 finite distortion coefficients k1,k2,p1,p2[,k3], got '0.1,0.2,0.3'"),
        ("0.1,0.2,0.3,0.4,0.5,0.6", "expected 4 or 5 finite distortion coefficients"),
        ("0.1,nan,0,0", "expected 4 or 5 finite"),
        ("0.1,x,0,0", "expected 4 or 5 finite"),
    ],
)
def test_a_bad_dist_option_is_refused_at_parse_time(tmp_path, capsys, value, reason):
    from pairvo.pipelines.infer import cli

    rc = cli(["--input", "tum:x", "--out", str(tmp_path / "t.txt"), "--dist", value])
    parse_error(capsys, rc, "--dist", reason)


def test_conflicting_or_partial_camera_options_are_one_line(tmp_path):
    root = plain_folder(tmp_path / "room")
    calib = tmp_path / "c.txt"
    calib.write_text("60 61 32 24\n")
    with pytest.raises(InputError, match="not both"):
        open_input(f"tum:{root}", calib=calib, dist=(0.1, 0, 0, 0))
    with pytest.raises(InputError, match="--dist goes with the camera matrix: also pass --fx --fy --cx --cy"):
        open_input(f"tum:{root}", dist=(0.1, 0, 0, 0))
    with pytest.raises(InputError, match="also pass --cx --cy"):
        open_input(f"tum:{root}", fx=60, fy=61)
    with pytest.raises(InputError, match=r"--fx/--fy/--cx/--cy: focal length fx=60000 px"):
        open_input(f"tum:{root}", fx=60000, fy=61, cx=32, cy=24)  # checked where it enters, not at the first pair
    with pytest.raises(InputError, match=r"--dist: lens distortion k1 k2 p1 p2 = -5 0 0 0 folds the image"):
        open_input(f"tum:{root}", fx=60, fy=61, cx=32, cy=24, dist=(-5, 0, 0, 0)).read_image(0)
    with pytest.raises(ConfigError, match="tum: sources bring their own timestamps and ground truth"):
        open_input(f"tum:{root}", fx=60, fy=61, cx=32, cy=24, fps=30.0)


def test_distortion_for_a_source_that_cannot_undo_it_is_refused(tmp_path):
    images = tmp_path / "images"
    images.mkdir()
    cv2.imwrite(str(images / "0.png"), np.zeros((48, 64), np.uint8))
    calib = tmp_path / "c.txt"
    calib.write_text("60 61 32 24 0.1 0 0 0\n")
    with pytest.raises(InputError, match=r"c\.txt: lens distortion \(k1 k2 p1 p2 \[k3\]\) is undone for tum: and bag:"):
        open_input(images, calib=calib)
    with pytest.raises(InputError, match=r"--dist: lens distortion .* is undone for tum: and bag: sources only"):
        open_input(images, fx=60, fy=61, cx=32, cy=24, dist=(0.1, 0, 0, 0))
    with pytest.raises(InputError, match="is undone for tum: and bag: sources only"):
        read_camera_matrix(calib)
    calib.write_text("60 61 32 24 0 0 0 0 0\n")  # zero distortion: nothing to undo
    assert open_input(images, calib=calib).intrinsics.fx == 60


# ------------------------------------------------------------------------------- the commands


def test_vo_infer_runs_a_tum_folder_with_the_options_and_records_them(frames, tmp_path, capsys):
    from infer_helpers import INTRINSICS, save_untrained

    from pairvo.pipelines.infer import cli

    images = sorted(frames.glob("*.png"))[:4]
    root = write_tum_folder(tmp_path / "office", [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in images])
    run_dir = save_untrained(tmp_path / "run")
    out = tmp_path / "t.txt"
    rc = cli(["--model", str(run_dir), "--input", f"tum:{root}", *INTRINSICS, "--out", str(out), "--no-progress"])
    summary = capsys.readouterr().out
    assert rc == 0 and "intrinsics: --fx/--fy/--cx/--cy; no lens distortion" in summary, summary
    record = json.loads(out.with_name("t.txt.json").read_text())
    assert record["intrinsics_from"] == "--fx/--fy/--cx/--cy; no lens distortion"
    assert len(out.read_text().splitlines()) == 4


def test_extract_features_takes_a_tum_camera_on_the_command_line_and_in_a_job_file(tmp_path, fr1_frame):
    from pairvo.pipelines.extract_features import build_parser, command_line_sources
    from pairvo.pipelines.extraction.sources import load_job_file, resolve_sources

    root = write_tum_folder(tmp_path / "hall", [fr1_frame, fr1_frame])
    args = build_parser().parse_args(
        ["--source", f"tum:{root}", "--scenario", "hand", "--out", str(tmp_path / "o"), "--fx", "517.3"]
        + ["--fy", "516.5", "--cx", "318.6", "--cy", "255.3", "--dist", "0.2624,-0.9531,-0.0054,0.0026,1.1633"]
    )
    (job,) = resolve_sources(command_line_sources(args))
    assert job.intrinsics["fx"] == pytest.approx(546.8, abs=0.05)
    assert "--fx/--fy/--cx/--cy/--dist; lens distortion k1 k2 p1 p2 k3" in job.intrinsics_from
    yaml = tmp_path / "job.yaml"
    yaml.write_text(
        f"sources:\n  - source: 'tum:{root}'\n    scenario: hand\n    fx: 517.3\n    fy: 516.5\n    cx: 318.6\n"
        "    cy: 255.3\n    dist: [0.2624, -0.9531, -0.0054, 0.0026, 1.1633]\n"
    )
    (same,) = resolve_sources(load_job_file(yaml)[0])
    assert same.intrinsics == job.intrinsics
    yaml.write_text(f"sources:\n  - source: 'tum:{root}'\n    scenario: hand\n    fx: 500\n    dist: [0.1, 0.2]\n")
    with pytest.raises(InputError, match=r"job\.yaml:5: dist: expected 4 or 5 finite distortion coefficients"):
        load_job_file(yaml)
    yaml.write_text(f"sources:\n  - {{source: 'tum:{root}', scenario: hand, fps: 30}}\n")
    with pytest.raises(ConfigError, match="fps are for video: and folder: sources; tum: sources take a camera"):
        resolve_sources(load_job_file(yaml)[0])
