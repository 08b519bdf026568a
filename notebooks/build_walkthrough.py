"""Writes walkthrough.ipynb from the cells below (edit here, then run this file).

Keeping the cells in a .py file gives readable diffs; the tests execute the notebook itself.
"""
from pathlib import Path

import nbformat

CELLS = [
    ("md", "# pairvo walk-through\n\nReads the real KITTI 06 clip from `../shared/data`, looks at a "
           "frame, draws the ground-truth trajectory, and scores a reference estimate with the same "
           "metrics as the KITTI devkit and evo. Run `make demo` first for the other stages' outputs."),
    ("code", "from pathlib import Path\nimport numpy as np\nimport matplotlib.pyplot as plt\n"
             "from pipelines.readers import open_sequence\n"
             "from pipelines.geometry import relative_motion_6dof, path_lengths\n"
             "from pipelines.evaluate_trajectory import evaluate_files\n"
             "SHARED = Path.cwd().resolve().parents[1] / 'shared' / 'data'\n"
             "if not SHARED.is_dir():\n    SHARED = Path.cwd().resolve().parent / 'shared' / 'data'\n"
             "assert SHARED.is_dir(), SHARED"),
    ("md", "## One sequence, read lazily\nThe reader decodes one image at a time; poses are camera-to-world."),
    ("code", "seq = open_sequence(f\"kitti:{SHARED / 'kitti/06-clip'}\")\n"
             "frame = seq.read_frame(0)\n"
             "print(len(seq), 'frames', frame.image.shape, 'fx =', seq.intrinsics.fx)\n"
             "plt.figure(figsize=(10, 3)); plt.imshow(frame.image, cmap='gray'); plt.axis('off');"),
    ("md", "## The motion target\nEach pair's relative motion `T_t⁻¹·T_{t+1}` in camera t's axes: "
           "translation (m) and rotation vector (rad). At 10 Hz, z is the forward speed / 10."),
    ("code", "motion = relative_motion_6dof(seq.poses)\n"
             "speed = np.linalg.norm(motion[:, :3], axis=1) / np.diff(seq.timestamps)\n"
             "print(f'path {path_lengths(seq.poses)[-1]:.1f} m, mean speed {speed.mean():.2f} m/s')\n"
             "fig, ax = plt.subplots(1, 2, figsize=(10, 3.5))\n"
             "ax[0].plot(seq.poses[:, 0, 3], seq.poses[:, 2, 3]); ax[0].set_aspect('equal'); "
             "ax[0].set_xlabel('x [m]'); ax[0].set_ylabel('z [m]')\n"
             "ax[1].plot(speed); ax[1].set_xlabel('pair'); ax[1].set_ylabel('speed [m/s]');"),
    ("md", "## Scoring an estimate\nORB-SLAM on KITTI 00 against its ground truth, SE(3)-aligned."),
    ("code", "m = evaluate_files(SHARED / 'trajectories/KITTI_00_gt.txt', SHARED / 'trajectories/KITTI_00_ORB.txt',\n"
             "                   'kitti', 'se3')\n"
             "{k: v for k, v in m.to_dict().items() if not isinstance(v, dict)}"),
]


def build() -> nbformat.NotebookNode:
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.cells = [nbformat.v4.new_markdown_cell(src) if kind == "md" else nbformat.v4.new_code_cell(src)
                for kind, src in CELLS]
    return nb


if __name__ == "__main__":
    out = Path(__file__).with_name("walkthrough.ipynb")
    nbformat.write(build(), out)
    print(f"wrote {out}")
