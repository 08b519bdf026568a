"""Writes walkthrough.ipynb from the cells below (edit here, then run this file).

Keeping the cells in a .py file gives readable diffs; the tests execute the notebook itself on a
small demo output (``PAIRVO_DEMO`` points at it; by default ``../outputs/demo`` from ``make demo``).
"""

from pathlib import Path

import nbformat

CELLS = [
    (
        "md",
        "# pairvo walk-through\n\nRun `make demo` first. This notebook reads its outputs: the Parquet "
        "dataset of matched-pair *sentences*, one sentence drawn over its image, a trajectory from a trained "
        "model, and the scenario report's numbers.",
    ),
    (
        "code",
        "import json, os\nfrom pathlib import Path\nimport numpy as np\nimport matplotlib.pyplot as plt\n"
        "import pyarrow.compute as pc\n"
        "from pairvo.features.pair_tables import open_table, read_manifest\n"
        "from pairvo.pipelines.readers import open_sequence\n"
        "DEMO = Path(os.environ.get('PAIRVO_DEMO', '../outputs/demo')).resolve()\n"
        "FEATURES = DEMO / 'features'\n"
        "assert (FEATURES / '_manifest.json').is_file(), f'run make demo first ({FEATURES})'\n"
        "manifest = read_manifest(FEATURES)\n"
        "print('preset', manifest['config']['name'], '| fingerprint', manifest['fingerprint'])",
    ),
    (
        "md",
        "## The dataset: one row per pair (a sentence), one row per match (a token)\n"
        "Both tables are Hive-partitioned by scenario and sequence; pyarrow reads each as one dataset.",
    ),
    (
        "code",
        "pairs = open_table(FEATURES, 'pairs').to_table()\n"
        "matches = open_table(FEATURES, 'matches')\n"
        "for scen in sorted(set(pairs['scenario'].to_pylist())):\n"
        "    sel = pairs.filter(pc.field('scenario') == scen)\n"
        "    n = sel['n_matches'].to_numpy()\n"
        '    print(f"{scen:22s} {len(sel):5d} pairs, matches per pair median {np.median(n):.0f}, "\n'
        "          f\"PSC inliers median {np.median(sel['n_psc_inliers'].to_numpy()):.0f}\")",
    ),
    (
        "md",
        "## One sentence over its image\nGreen: PSC-RANSAC inliers; red: rejected matches "
        "(on rendered data, moving objects among them).",
    ),
    (
        "code",
        "seq = next(s for s in manifest['sequences'] if s['split'] == 'test' and s['kind'] == 'synthetic')\n"
        "t = 10\n"
        "reader = open_sequence(seq['source'])\n"
        "img = reader.read_image(t)\n"
        "flt = ((pc.field('scenario') == seq['scenario']) & (pc.field('sequence') == seq['sequence'])\n"
        "       & (pc.field('pair') == t))\n"
        "m = matches.to_table(filter=flt)\n"
        "u0, v0, u1, v1 = (m[c].to_numpy() for c in ('u0', 'v0', 'u1', 'v1'))\n"
        "inl = m['psc_inlier'].to_numpy(zero_copy_only=False)\n"
        "plt.figure(figsize=(11, 3.6)); plt.imshow(img, cmap='gray')\n"
        "for sel, col in ((inl, 'lime'), (~inl, 'red')):\n"
        "    plt.plot(np.stack([u0[sel], u1[sel]]), np.stack([v0[sel], v1[sel]]), '-', color=col, lw=0.8)\n"
        "plt.title(f\"{seq['scenario']}/{seq['sequence']} pair {t}: {inl.sum()} inliers of {len(inl)} matches\")\n"
        "plt.axis('off');",
    ),
    (
        "md",
        "## A trajectory from a trained model\nThe LSTM runs statefully over the whole test sequence; "
        "relative motions are composed by right-multiplication.",
    ),
    (
        "code",
        "from pairvo.models.train import load_model, predict_sequence\nfrom pairvo.models.data import load_split\n"
        "from pairvo.core.geometry import compose_relative\nfrom pairvo.core.evaluation import evaluate_poses\n"
        "runs = [p for name in (seq['scenario'], 'all') for p in sorted((DEMO / 'runs').glob(name + '-*'))]\n"
        "run = next(p for p in runs if (p / 'model.pt').is_file())  # the in-scenario model if there is one\n"
        "net, meta = load_model(run)\n"
        "spec = meta['feature_spec']\n"
        "test = [s for s in load_split(FEATURES, [seq['scenario']], 'test', spec['tokens_per_pair'])\n"
        "        if s.name.endswith(seq['sequence'])][0]\n"
        "est = compose_relative(predict_sequence(net, test))\n"
        "gt = compose_relative(test.target.astype(float))\n"
        "metrics = evaluate_poses(gt, est, 'se3', test.timestamps)\n"
        "plt.figure(figsize=(5, 4)); plt.plot(gt[:, 0, 3], gt[:, 2, 3], 'k', label='ground truth')\n"
        "plt.plot(est[:, 0, 3], est[:, 2, 3], 'tab:red', label='pairvo LSTM'); plt.axis('equal'); plt.legend()\n"
        "plt.title(f'{test.name}: ATE {metrics.ate.rmse:.2f} m, anchored drift {metrics.drift_pct:.1f} %');",
    ),
    ("md", "## The scenario report's numbers"),
    (
        "code",
        "results = json.loads((DEMO / 'report' / 'results.json').read_text())\n"
        "for c in results['cells']:\n"
        "    print(f\"{c['method']:22s} train {c['train']:10s} test {c['test']:20s} ({c['data']:9s}) \"\n"
        "          f\"ATE {c['ate_se3_m']:.3f} m\")\n"
        "results['goals']",
    ),
]


def build() -> nbformat.NotebookNode:
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.cells = [
        nbformat.v4.new_markdown_cell(src) if kind == "md" else nbformat.v4.new_code_cell(src) for kind, src in CELLS
    ]
    return nb


if __name__ == "__main__":
    out = Path(__file__).with_name("walkthrough.ipynb")
    nbformat.write(build(), out)
    print(f"wrote {out}")
