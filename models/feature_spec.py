"""The model's *feature spec*: the token and pair columns it reads, and the code that trained it.

The column lists below travel inside the checkpoint (:func:`feature_spec`); a model whose spec
differs from this code's columns, or a dataset whose schema version differs from the model's, is
refused (:func:`check_spec`). :func:`code_version` hashes the modules that decide what a run trains.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

from pairvo.core.config import code_digest
from pairvo.core.errors import InputError
from pairvo.features.schema import SCHEMA_VERSION, PairStatus

if TYPE_CHECKING:  # pyarrow and OpenCV only when a dataset is checked
    from pairvo.features.pair import FeatureConfig

#: token features, in order (computed in :func:`pairvo.models.sentences.token_features`); pixel-valued
#: ones are divided by the focal length, so a model does not depend on the resolution it was trained at
TOKEN_FEATURES = (
    "x0",
    "y0",
    "dx",
    "dy",
    "distance",
    "ratio",
    "log_response0",
    "size0_f",
    "ransac_inlier",
    "psc_inlier",
    "clustered",
    "sampson_f",
    "road_inlier",
    "road_depth_ratio",
)
#: pair columns, in order; the first six are the geometry prior of :class:`pairvo.models.net.MotionNet`
PAIR_FEATURES = (
    "e_rx",
    "e_ry",
    "e_rz",
    "e_tx",
    "e_ty",
    "e_tz",
    "rot_valid",
    "dir_valid",
    "log_n_kp0",
    "log_n_kp1",
    "log_n_matches",
    "log_n_ransac",
    "log_n_psc",
    "n_clusters",
    "n_rejected_clusters",
    "median_flow_f",
    "brightness0",
    "brightness1",
    "normalised0",
    "normalised1",
    "log_blur0",
    "log_blur1",
    "dt",
    "road_step",
    "log_n_road",
    "road_spread",
    "road_pitch",
    "road_roll",
    "road_step_smooth",
    "log_road_support",
    "road_curvature",
    "carried_log_ratio",
    "carried_sigma",
    "log_carried_links",
    "road_step_fused",
    "road_step_fused_sigma",
) + tuple(f"status_{s.value}" for s in PairStatus)
TARGET = ("gt_tx", "gt_ty", "gt_tz", "gt_rx", "gt_ry", "gt_rz")
GEOMETRY_COLUMNS = 8  # e_r, e_t, and their validity flags: what the "no geometry" ablation drops


def default_net_config() -> dict:
    """The MotionNet options that point into :data:`PAIR_FEATURES` (the geometry and road priors)."""
    return {
        "prior_rot_idx": (0, 1, 2),
        "prior_dir_idx": (3, 4, 5),
        "rot_valid_idx": PAIR_FEATURES.index("rot_valid"),
        "dir_valid_idx": PAIR_FEATURES.index("dir_valid"),
        # the step the learned ratio multiplies: the road cue fused with the scale carried through
        # tracked points (pairvo.features.carried_scale), so the untrained model is the tracked rule
        "ground_step_idx": PAIR_FEATURES.index("road_step_fused"),
        "ground_count_idx": PAIR_FEATURES.index("log_road_support"),
        # the learned ratio moves the step by at most 3 of the fused cue's sigmas
        "ground_sigma_idx": PAIR_FEATURES.index("road_step_fused_sigma"),
        "ground_ratio_sigmas": 3.0,
    }


#: the modules whose code decides what a run trains: the columns (this module), the tensors built
#: from the dataset (:mod:`pairvo.models.sentences`, :mod:`pairvo.models.data`, and the road cue they compute with
#: :mod:`pairvo.features.road_plane`), the windows, the network, its loss and the training loop with its
#: options. :func:`code_version` hashes these and nothing else, so editing the export, the ONNX
#: runtime, the streaming session or the logging does not retrain a model.
TRAINING_MODULES = (
    "pairvo.models.feature_spec",
    "pairvo.models.sentences",
    "pairvo.models.data",
    "pairvo.models.windows",
    "pairvo.models.net",
    "pairvo.models.lit",
    "pairvo.models.train",
    "pairvo.models.train_config",
    "pairvo.features.road_plane",
    "pairvo.features.road_photometric",
    "pairvo.features.carried_scale",
)


def code_version() -> str:
    """12 hex digits over the source of :data:`TRAINING_MODULES`: a run trained by other code is not reused."""
    return code_digest(TRAINING_MODULES, digits=12)


def feature_spec(tokens_per_pair: int, camera: dict | None = None) -> dict:
    """What a model was trained on: the columns, and the camera (``width``, ``height``, ``fx`` …)
    of its training images, to which ``vo-infer`` resizes its input by default."""
    return {
        "schema_version": SCHEMA_VERSION,
        "tokens_per_pair": tokens_per_pair,
        "camera": camera,
        "token_features": list(TOKEN_FEATURES),
        "pair_features": list(PAIR_FEATURES),
    }


def check_spec(spec: dict, dataset_schema_version: int | None, source: str) -> None:
    """Refuse a dataset that a checkpoint was not trained for (``dataset_schema_version`` None: the
    dataset records none)."""
    if spec.get("schema_version") != dataset_schema_version:
        raise InputError(
            source,
            f"feature schema version {dataset_schema_version} does not match the model's "
            f"{spec.get('schema_version')}; re-extract features or retrain",
        )
    differences = []
    for kind, ours in (("token", TOKEN_FEATURES), ("pair", PAIR_FEATURES)):
        theirs = list(spec.get(f"{kind}_features", []))
        if theirs == list(ours):
            continue
        only_model = [c for c in theirs if c not in ours]
        only_code = [c for c in ours if c not in theirs]
        differences.append(
            f"{kind} columns "
            + (
                "; ".join(
                    part
                    for part in (
                        f"the model's {only_model} are not computed" if only_model else "",
                        f"{only_code} are new" if only_code else "",
                    )
                    if part
                )
                or "in another order"
            )
        )
    if differences:
        raise InputError(
            source,
            "the model was trained on other feature columns than this code computes ("
            + "; ".join(differences)
            + "): it comes from another version of pairvo; "
            "retrain it with train-lstm (make demo retrains the demo's models)",
        )


class Mismatch(NamedTuple):
    """Why a dataset's sequence is not what a model (or a scenario config's preset) wants:
    ``holder`` (``sequence park/test-00``, or ``the dataset``), the config that extracted it
    (``have``; None: the manifest records none, ``fingerprint`` its key) and the ``differing``
    settings (``detect.normalise``, ...)."""

    holder: str
    have: FeatureConfig | None
    fingerprint: str | None
    differing: tuple[str, ...]


def settings_differ(want: FeatureConfig, have: FeatureConfig) -> tuple[str, ...]:
    """The extraction settings (``section.key``) in which ``have`` differs from ``want``; empty when
    they extract the same pairs. **The one compatibility rule** of a model and a dataset, used by
    every job (train-lstm, evaluate, the scenario report's shipped models, vo-infer's ``--preset``):
    every setting that decides a pair must be equal, that is :meth:`FeatureConfig.to_dict
    <pairvo.features.pair.FeatureConfig.to_dict>` without ``name`` (what :meth:`FeatureConfig.fingerprint
    <pairvo.features.pair.FeatureConfig.fingerprint>` without arguments hashes). The preset's name and the
    job's chunk size (``job.chunk_frames``) do not count: chunks only split the work, and a pair is
    the same in any chunk."""

    def flat(conf: FeatureConfig) -> dict[str, object]:
        return {
            f"{k}.{kk}" if kk else k: vv
            for k, v in conf.to_dict().items()
            if k != "name"
            for kk, vv in (v.items() if isinstance(v, dict) else [("", v)])
        }

    a, b = flat(want), flat(have)
    return tuple(sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k)))


def dataset_mismatch(want: FeatureConfig, manifest: dict, sequences: list[dict] | None = None) -> Mismatch | None:
    """The first of ``sequences`` (entries of the dataset's ``manifest``; None: the dataset's latest
    extraction) not extracted with ``want``'s settings (:func:`settings_differ`), or None."""
    from pairvo.features.pair import FeatureConfig
    from pairvo.features.pair_tables import sequence_config  # pyarrow and OpenCV only when a dataset is checked

    for entry in [None] if sequences is None else sequences:
        holder = "the dataset" if entry is None else f"sequence {entry.get('scenario')}/{entry.get('sequence')}"
        fp, theirs = sequence_config(manifest, entry)
        if not theirs:
            return Mismatch(holder, None, fp, ())
        have = FeatureConfig.from_dict(theirs, "the dataset")
        differing = settings_differ(want, have)
        if differing:
            return Mismatch(holder, have, fp, differing)
    return None


def features_mismatch(meta: dict, manifest: dict, sequences: list[dict] | None = None) -> str | None:
    """Why a model (its metadata ``meta``) was not trained on the features of ``sequences``
    (entries of the dataset's ``manifest``; None: the dataset's latest extraction), or None.

    The model's side of :func:`dataset_mismatch` (evaluate and the scenario report use it; train-lstm
    checks its scenario config's preset with :func:`dataset_mismatch`, vo-infer its ``--preset``
    with :func:`settings_differ`): by content, not by the preset's name nor the job's chunk size.
    A model without ``feature_config`` (older metadata) is compared by its ``features_fingerprint``,
    which covered the chunk size."""
    from pairvo.features.pair import FeatureConfig
    from pairvo.features.pair_tables import sequence_config  # pyarrow and OpenCV only when a dataset is checked

    mine = meta.get("feature_config")
    if not mine:
        for entry in [None] if sequences is None else sequences:
            holder = "the dataset" if entry is None else f"sequence {entry.get('scenario')}/{entry.get('sequence')}"
            fp, _ = sequence_config(manifest, entry)
            if fp != meta.get("features_fingerprint"):
                return f"it was trained on features {meta.get('features_fingerprint')}, {holder} holds {fp}"
        return None
    want = FeatureConfig.from_dict(mine, "the model")
    found = dataset_mismatch(want, manifest, sequences)
    if found is None:
        return None
    if found.have is None:
        return f"{found.holder} records no extraction preset (fingerprint {found.fingerprint})"
    return (
        f"it was trained on {want.name!r} features ({want.fingerprint()}), "
        f"{found.holder} holds {found.have.name!r} ({found.have.fingerprint()}; "
        f"differing: {', '.join(found.differing[:4])})"
    )
