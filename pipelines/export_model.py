"""``export-model RUN_DIR --out model.onnx``: a trained model as one ONNX file for ``vo-infer --backend onnx``.

Thin shell over :func:`pairvo.models.export.export_onnx` (weights, normalisation, feature spec and the
extraction preset in one file; checked against torch within 1e-5 before it is written).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from pairvo.models.checkpoint import check_model_file
from pairvo.pipelines.common.cli import run as run_cli
from pairvo.pipelines.common.cli import setup_logging
from pairvo.pipelines.common.guards import Output, check_outputs, model_files, output_file


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="export-model", description=__doc__.splitlines()[0].split(": ", 1)[1])
    p.add_argument("run_dir", type=Path, help="a train-lstm run folder (or its model.pt)")
    p.add_argument("--out", type=output_file, required=True, help="the .onnx file to write")
    p.add_argument("--overwrite", action="store_true", help="re-export even if OUT is already this model's export")
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def _main(args: argparse.Namespace) -> int:
    from pairvo.models.export import export_onnx  # torch and onnx only when exporting, not for --help
    from pairvo.models.onnx_runtime import OnnxMotionModel  # onnxruntime likewise

    setup_logging(args.verbose)
    source = check_model_file(args.run_dir)  # "not a pairvo model: …" for garbage, empty or foreign files
    check_outputs([Output(args.out)], [args.run_dir, source, *model_files(args.run_dir)])
    out = export_onnx(args.run_dir, args.out, overwrite=args.overwrite)
    meta = OnnxMotionModel(out).meta
    preset = (meta.get("feature_config") or {}).get("name", "unknown")
    print(
        f"{out} ({out.stat().st_size / 1e6:.2f} MB; preset {preset}, "
        f"{meta['feature_spec']['tokens_per_pair']} tokens per pair): vo-infer --model {out} --backend onnx …"
    )
    return 0


def cli(argv: Sequence[str] | None = None) -> int:
    return run_cli(build_parser(), _main, argv)


if __name__ == "__main__":
    raise SystemExit(cli())
