"""Issue 24's "further bad inputs": what a probe of all nine commands found beyond the listed items
(benchmarks/bad_input_probe.md), each a one-line refusal now instead of a traceback, a misleading
message or a silent wrong result."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from cli_assertions import one_line_error, parse_error
from infer_helpers import CX, CY, FX, FY, INTRINSICS

from pairvo import configs
from pairvo.core.errors import ConfigError, InputError
from pairvo.core.trajectory_io import read_kitti_poses, read_timestamps
from pairvo.features.pair import FeatureConfig
from pairvo.pipelines.evaluate_trajectory import cli as evaluate_trajectory_cli
from pairvo.pipelines.export_model import cli as export_cli
from pairvo.pipelines.infer import cli as infer_cli
from pairvo.pipelines.readers import CameraIntrinsics, ImageFolderReader, open_input
from pairvo.pipelines.training.scenario import load_scenario_config

REPO = configs.checkout_root()  # the checkout whose code runs
SIFT = REPO / "configs" / "extract" / "sift.yaml"

# ------------------------------------------------------------------------------------------ config values


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        # each was taken as it was: OpenCV's traceback for the first two, PSC stayed on for "no"
        ("n_features: 2000", "n_features: 2000.7", "detect.n_features must be an integer, got 2000.7"),
        ("n_features: 2000", "n_features: .nan", "detect.n_features must be an integer, got nan"),
        ("enabled: true", 'enabled: "no"', "psc.enabled must be true or false, got 'no'"),
        ("ratio: 0.8", "ratio: .inf", "match.ratio must be a finite number, got inf"),
    ],
)
def test_preset_values_are_checked_against_their_types_with_file_and_line(tmp_path, old, new, needle):
    text = SIFT.read_text()
    assert old in text
    path = tmp_path / "preset.yaml"
    path.write_text(text.replace(old, new))
    line = next(i for i, row in enumerate(path.read_text().splitlines(), 1) if new in row)
    with pytest.raises(ConfigError) as err:
        FeatureConfig.from_dict(configs.load_yaml(path), path)
    assert str(err.value).startswith(f"{path}:{line}: ") and needle in str(err.value)


def test_loose_spellings_of_one_value_are_taken_unchanged(tmp_path):
    path = tmp_path / "preset.yaml"
    path.write_text(SIFT.read_text().replace("n_features: 2000", "n_features: 2000.0").replace("seed: 0", 'seed: "3"'))
    conf = FeatureConfig.from_dict(configs.load_yaml(path), path)
    assert conf.detect.n_features == 2000 and isinstance(conf.detect.n_features, int) and conf.seed == 3
    plain = FeatureConfig.from_dict(configs.load_yaml(SIFT), SIFT)
    assert plain.fingerprint(chunk_frames=200) == FeatureConfig.from_dict(plain.to_dict()).fingerprint(chunk_frames=200)


def test_a_range_check_of_a_section_names_the_file_and_line(tmp_path):
    path = tmp_path / "preset.yaml"
    path.write_text(SIFT.read_text().replace("n_features: 2000", "n_features: -5"))
    with pytest.raises(ConfigError) as err:
        FeatureConfig.from_dict(configs.load_yaml(path), path)
    assert str(err.value) == f"{path}:4: detect.n_features must be >= 8, got -5"  # was without the file


def test_one_name_for_a_list_is_a_list_of_one_not_its_letters(tmp_path):
    path = tmp_path / "scenario.yaml"
    text = (REPO / "configs" / "scenarios" / "park.yaml").read_text()
    path.write_text(text.replace("train_scenarios: [park]", "train_scenarios: park"))
    assert load_scenario_config(path).train_scenarios == ("park",)  # was ('p', 'a', 'r', 'k')


# ------------------------------------------------------------------------------------------ options


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["--input", "IN", "--out", ""], "--out"),  # was a traceback (PosixPath('.') has an empty name)
        (["--input", "", "--out", "o.txt"], "--input"),  # was the current folder read as the images
        (["--input", "IN", "--out", "o.txt", "--calib="], "--calib"),
        (["--input", "IN", "--out", "o.txt", "--cal", ""], "--cal"),  # an abbreviation is named as typed
    ],
)
def test_an_empty_option_value_is_refused_at_parse_time(frames, tmp_path, capsys, argv, option):
    argv = [str(frames) if a == "IN" else a for a in argv]
    parse_error(capsys, infer_cli(argv), option, "expected a value, got an empty string")


def test_an_empty_positional_is_refused_at_parse_time(tmp_path, capsys):
    parse_error(capsys, export_cli(["", "--out", str(tmp_path / "m.onnx")]), "a positional argument", "empty string")


def test_a_file_output_ending_in_a_slash_is_refused(frames, tmp_path, capsys):
    folder = f"{tmp_path / 'newdir'}/"
    rc = infer_cli(["--input", str(frames), *INTRINSICS, "--out", folder])
    parse_error(capsys, rc, "--out", "ends with '/', which names a folder")
    assert not (tmp_path / "newdir").exists()  # was a trajectory file named newdir
    gt = str(tmp_path / "gt.txt")
    np.savetxt(gt, np.tile(np.eye(4)[:3].reshape(1, 12), (3, 1)))
    rc = evaluate_trajectory_cli(["--gt", gt, "--est", gt, "--format", "kitti", "--plot", folder])
    parse_error(capsys, rc, "--plot", "names a folder")
    parse_error(capsys, export_cli([str(tmp_path), "--out", folder]), "--out", "names a folder")


# ------------------------------------------------------------------------------------------ readers


def test_a_file_opencv_opens_without_a_frame_size_is_no_video(tmp_path, capsys):
    junk = tmp_path / "junk.png"
    junk.write_bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    with pytest.raises(InputError, match="OpenCV cannot open this video"):
        open_input(junk, fx=FX, fy=FY, cx=CX, cy=CY)  # was ValueError: image size must be positive, got 0x0
    rc = infer_cli(["--input", str(junk), *INTRINSICS, "--out", str(tmp_path / "o.txt"), "--no-progress"])
    one_line_error(capsys, rc, str(junk), "OpenCV cannot open this video")


def test_frame_rates_outside_the_range_are_refused(frames, tmp_path, capsys):
    base = ["--input", str(frames), *INTRINSICS, "--out", str(tmp_path / "o.txt"), "--no-progress"]
    # 1e-300: steps 1e300 s apart, NaN motion blamed on the model's weights
    parse_error(capsys, infer_cli([*base, "--fps", "1e-300"]), "--fps", "expected a finite number >= 0.01")
    parse_error(capsys, infer_cli([*base, "--fps", "1e300"]), "--fps", "at most 10000")
    with pytest.raises(InputError, match=r"frame rate must be 0\.01–10000 frames/s, got 1e-300"):
        ImageFolderReader(frames, CameraIntrinsics(FX, FY, CX, CY, 320, 240), fps=1e-300)


@pytest.mark.parametrize(
    ("fx", "needle"), [("1e300", "fx=1e+300 px gives a field of view of 0.00°"), ("0.5", "fx=0.5")]
)
def test_implausible_focal_lengths_are_refused_naming_what_gave_them(frames, tmp_path, capsys, fx, needle):
    out = ["--out", str(tmp_path / "o.txt"), "--no-progress"]
    rc = infer_cli(["--input", str(frames), "--fx", fx, "--fy", str(FY), "--cx", str(CX), "--cy", str(CY), *out])
    one_line_error(capsys, rc, "--fx/--fy/--cx/--cy", needle, "expected 0.5–170°")  # was every pair degenerate
    calib = tmp_path / "calib.txt"
    calib.write_text(f"{FX} 1e300 {CX} {CY}\n")
    one_line_error(capsys, infer_cli(["--input", str(frames), "--calib", str(calib), *out]), str(calib), "fy=1e+300")


def test_ordinary_focal_lengths_pass():
    from pairvo.core.limits import check_camera_matrix

    check_camera_matrix(707.0912, 707.0912, 601.8873, 183.1104, 1226, 370)  # KITTI 06
    check_camera_matrix(FX, FY, CX, CY, 320, 240)


# ------------------------------------------------------------------------------------------ text encodings


def test_a_comment_in_another_encoding_is_skipped_like_any_comment(shared_data, tmp_path):
    gt = shared_data / "kitti" / "06-clip" / "poses.txt"
    path = tmp_path / "poses.txt"
    path.write_bytes("# caméra 0, Höhe 1,65 m\n".encode("latin-1") + gt.read_bytes())
    assert read_kitti_poses(path).shape == (51, 4, 4)  # was "not a text file"


def test_a_data_line_that_is_not_utf8_names_its_line_and_byte(tmp_path):
    path = tmp_path / "times.txt"
    path.write_bytes(b"0\n0.1\n0.2\xe9\n")
    with pytest.raises(InputError) as err:
        read_timestamps(path)
    assert str(err.value) == f"{path}:3: not UTF-8 text (byte 0xe9): save the file as UTF-8"
    shutil.copy(REPO / "models" / "pretrained" / "park" / "model.pt", path)
    with pytest.raises(InputError, match=r"times.txt: not a text file \(binary data\)"):
        read_timestamps(path)


# ------------------------------------------------------------------------------------------ commands


def test_a_one_frame_source_is_refused_before_the_dataset_is_made(frames, tmp_path, capsys):
    from pairvo.pipelines.extract_features import cli as extract_cli

    one = tmp_path / "one"
    one.mkdir()
    shutil.copy(sorted(frames.glob("*.png"))[0], one / "000000.png")
    out = tmp_path / "ds"
    argv = ["--source", f"folder:{one}", *INTRINSICS, "--scenario", "s", "--split", "train", "--out", str(out)]
    rc = extract_cli([*argv, "--no-progress"])  # was FileNotFoundError: ds/pairs, with ds left behind
    one_line_error(capsys, rc, str(one), "1 frame(s): a sequence needs at least 2 frames")
    assert not out.exists()


def test_synthesize_bounds_its_frame_and_sequence_counts(tmp_path, capsys):
    from pairvo.pipelines.synthesize import cli as synth_cli

    base = ["--scenario", "park", "--out", str(tmp_path / "s")]
    parse_error(capsys, synth_cli([*base, "--frames", "100000000000"]), "--frames", "at most 100000")  # was 7 TiB
    parse_error(capsys, synth_cli([*base, "--sequences", "100000000000"]), "--sequences", "at most 10000")


def test_a_file_for_a_folder_is_said_to_be_a_file(tmp_path, capsys):
    from pairvo.pipelines.evaluate import cli as evaluate_cli
    from pairvo.pipelines.synthesize import cli as synth_cli

    a_file = tmp_path / "notes.txt"
    a_file.write_text("x\n")
    rc = synth_cli(["--scenario", "park", "--frames", "3", "--preset-dir", str(a_file), "--out", str(tmp_path / "s")])
    one_line_error(capsys, rc, str(a_file), "(--preset-dir) is a file, expected a folder")  # was notes.txt/park.yaml
    rc = evaluate_cli(["--features", str(tmp_path), str(a_file)])  # was "--out cannot be created: … not a folder"
    one_line_error(capsys, rc, str(a_file), "RUN_DIR (a train-lstm run folder) is a file")


def test_two_images_of_one_frame_are_refused(frames, tmp_path, capsys):
    import cv2

    both = tmp_path / "both"
    shutil.copytree(frames, both)
    first = sorted(both.glob("*.png"))[0]
    cv2.imwrite(str(first.with_suffix(".jpg")), cv2.imread(str(first)))
    rc = infer_cli(["--input", str(both), *INTRINSICS, "--out", str(tmp_path / "o.txt"), "--no-progress"])
    # was every frame twice, the pairs between the copies held still as no_motion
    one_line_error(capsys, rc, str(both), f"{first.stem}.jpg and {first.name} are both frame {first.stem}")


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("sources:\n  - {source: 5, scenario: s, split: train}\n", ":2: source: expected KIND:PATH, got 5"),
        ("preset: [sift]\nsources:\n  - {source: 'kitti:/x', scenario: s}\n", ":1: preset: expected a preset name"),
    ],
)
def test_job_file_names_must_be_text(tmp_path, text, needle):
    from pairvo.pipelines.extraction.sources import load_job_file

    path = tmp_path / "job.yaml"
    path.write_text(text)
    with pytest.raises(InputError) as err:  # was the str() of the value looked up, without the file
        load_job_file(path)
    assert str(err.value).startswith(str(path)) and needle in str(err.value)


def test_a_times_file_for_tum_rows_is_refused_not_ignored(shared_data, capsys):
    tum = str(shared_data / "trajectories" / "freiburg1_xyz-groundtruth.txt")
    times = str(shared_data / "kitti" / "06-clip" / "times.txt")
    rc = evaluate_trajectory_cli(["--gt", tum, "--est", tum, "--format", "tum", "--gt-times", times])
    one_line_error(capsys, rc, times, "a times file is for KITTI poses")  # was exit 0, the file unused


# ------------------------------------------------------------------------------------------ train-lstm


@pytest.mark.parametrize(
    ("argv", "option", "reason"),
    [
        (["--lr", "1e300"], "--lr", "expected at most 1"),  # was RuntimeError: cannot be converted to float
        (["--batch-size", "100000000000000000000"], "--batch-size", "expected at most 1000000"),  # islice
    ],
)
def test_learning_rate_and_batch_size_are_bounded(tmp_path, capsys, argv, option, reason):
    from pairvo.pipelines.train_lstm import cli as train_cli

    parse_error(capsys, train_cli(["--scenario", "park", "--features", str(tmp_path), *argv]), option, reason)


def test_a_scenario_file_bounds_them_too(tmp_path):
    path = tmp_path / "scenario.yaml"
    text = (REPO / "configs" / "scenarios" / "park.yaml").read_text()
    path.write_text(text.replace("  batch_size: 16", "  batch_size: 100000000000000000000"))
    with pytest.raises(ConfigError, match=f"{path}:.*batch_size must be 1–1000000 windows"):
        load_scenario_config(path)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--devices", "banana"], "{'devices': 'banana'}: `devices` selected with `CPUAccelerator`"),
        (["--precision", "7"], "Precision '7' is invalid"),
        (["--trainer", "gradient_clip_val=nan"], "`gradient_clip_val` should be an int or a float"),
    ],
)
def test_trainer_values_lightning_refuses_are_one_line(tiny_features, tmp_path, capsys, argv, needle):
    from pairvo.pipelines.train_lstm import cli as train_cli

    base = ["--scenario", "park", "--features", str(tiny_features), "--runs", str(tmp_path), "--epochs", "1"]
    rc = train_cli([*base, "--no-progress", *argv])  # were TypeError / ValueError tracebacks
    one_line_error(capsys, rc, "Lightning refuses the trainer options", needle)


def test_no_sequences_says_what_the_dataset_holds_and_the_closest_name(tiny_features, tmp_path, capsys):
    from pairvo.pipelines.evaluate import cli as evaluate_cli

    run = REPO / "models" / "pretrained" / "park"
    rc = evaluate_cli(["--features", str(tiny_features), "--scenario", "prak", "--out", str(tmp_path / "e"), str(run)])
    one_line_error(capsys, rc, "(did you mean 'park'?)", "the dataset holds: park/test, park/train, park/val")


# ------------------------------------------------------------------------------------------ synth and corpus configs


def test_a_synth_preset_frame_rate_is_bounded_naming_the_file(tmp_path):
    from pairvo.core.scenarios import Scenario
    from pairvo.pipelines.synth.presets import load_synth_preset

    (tmp_path / "park.yaml").write_text(
        (REPO / "configs" / "synth" / "park.yaml").read_text().replace("  fps: 10.0", "  fps: 1e-300")
    )
    with pytest.raises(ConfigError) as err:  # was ValueError: Maximum allowed size exceeded, from numpy
        load_synth_preset(Scenario.PARK, preset_dir=tmp_path)
    assert str(err.value) == f"{tmp_path / 'park.yaml'}:9: camera.fps must be 0.01–10000 frames/s, got 1e-300"


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ("workers: 2", "workers: 100000", "workers must be 1–"),  # was a build started with them
        ("sequences: 12, frames: 400}", "sequences: 12, frames: 4000000}", "synth[3].frames must be 2–100000"),
    ],
)
def test_a_corpus_recipe_has_the_bounds_of_the_commands(tmp_path, old, new, needle):
    from pairvo.pipelines.corpus.chain import load_chain_config

    text = (REPO / "configs" / "corpus.yaml").read_text()
    assert old in text
    path = tmp_path / "corpus.yaml"
    path.write_text(text.replace(old, new))
    with pytest.raises(ConfigError) as err:
        load_chain_config(path)
    assert str(err.value).startswith(f"{path}:") and needle in str(err.value)
