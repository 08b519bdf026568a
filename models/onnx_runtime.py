"""Run an exported :class:`~pairvo.models.net.MotionNet` on onnxruntime — without torch or Lightning.

The ONNX file written by :func:`pairvo.models.export.export_onnx` carries everything inference needs:
the weights and the normalisation statistics in the graph, and in its ``metadata_props`` (key
:data:`METADATA_KEY`, a JSON object) the feature spec, the extraction preset the model was
trained on and the LSTM's size. Importing this module imports numpy and onnxruntime only
(tests check that ``torch`` stays out of ``sys.modules``).

Graph signature (float32 unless noted)::

    tokens (B, L, N, Ft), mask (B, L, N) bool, pairs (B, L, Fp), h (layers, B, H), c (layers, B, H)
    → motion (B, L, 6), h_out (layers, B, H), c_out (layers, B, H)
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from pairvo.core.errors import InputError
from pairvo.core.inputs import Expect, check_input

#: the key of the metadata_props entry holding pairvo's JSON metadata
METADATA_KEY = "pairvo"
INPUT_NAMES = ("tokens", "mask", "pairs", "h", "c")
OUTPUT_NAMES = ("motion", "h_out", "c_out")

OnnxState = tuple[np.ndarray, np.ndarray]


class OnnxMotionModel:
    """A MotionNet ONNX file on onnxruntime's CPU provider, stepped pair by pair.

    ``threads``: onnxruntime intra-op threads (1 = one core; the step is far too small to gain
    from more). ``meta``: the JSON metadata written at export (``feature_spec``,
    ``feature_config``, ``features_fingerprint``, ``net_config``, …).
    """

    def __init__(self, path: str | os.PathLike, threads: int | None = 1):
        import onnxruntime as ort  # only when a model is loaded: not in the CLIs' start-up

        self.path = check_input(
            path,
            Expect.FILE,
            "ONNX model file",
            missing="ONNX model file does not exist; write one with export-model RUN_DIR --out FILE",
        )
        opts = ort.SessionOptions()
        if threads is not None:
            opts.intra_op_num_threads = int(threads)
            opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(str(self.path), sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types for a bad file
            raise InputError(
                self.path,
                f"onnxruntime cannot load this model ({type(exc).__name__}: {str(exc).splitlines()[0][:200]})",
            ) from None
        props = self.session.get_modelmeta().custom_metadata_map
        if METADATA_KEY not in props:
            raise InputError(
                self.path,
                f"not a pairvo export: no {METADATA_KEY!r} metadata; write it with export-model RUN_DIR --out FILE",
            )
        self.meta: dict[str, Any] = json.loads(props[METADATA_KEY])
        net = self.meta["net_config"]
        self.layers, self.hidden = int(net["lstm_layers"]), int(net["lstm_hidden"])
        self.state: OnnxState | None = None

    @property
    def feature_spec(self) -> dict:
        return self.meta["feature_spec"]

    def zero_state(self, batch: int = 1) -> OnnxState:
        """The LSTM's initial state, as torch's ``state=None``: zeros, each (layers, batch, H)."""
        z = np.zeros((self.layers, batch, self.hidden), np.float32)
        return z, z.copy()

    def forward(
        self, tokens: np.ndarray, mask: np.ndarray, pairs: np.ndarray, state: OnnxState | None = None
    ) -> tuple[np.ndarray, OnnxState]:
        """(B, L, N, Ft), (B, L, N), (B, L, Fp), optional state → ((B, L, 6) float32, state)."""
        h, c = self.zero_state(tokens.shape[0]) if state is None else state
        motion, h, c = self.session.run(
            OUTPUT_NAMES,
            {
                "tokens": np.ascontiguousarray(tokens, np.float32),
                "mask": np.ascontiguousarray(mask, bool),
                "pairs": np.ascontiguousarray(pairs, np.float32),
                "h": h,
                "c": c,
            },
        )
        return motion, (h, c)

    def step(
        self, tokens: np.ndarray, mask: np.ndarray, pairs: np.ndarray, state: OnnxState | None = None
    ) -> tuple[np.ndarray, OnnxState]:
        """One pair: (N, Ft), (N,), (Fp,) → ((6,) float32, state), as ``MotionNet.step``."""
        motion, state = self.forward(tokens[None, None], mask[None, None], pairs[None, None], state)
        return motion[0, 0], state


def read_metadata(path: str | os.PathLike) -> dict[str, Any]:
    """pairvo's JSON metadata of an exported model (loads the session; no torch)."""
    return OnnxMotionModel(path).meta
