"""The README's Python example runs as written, and the example script draws its figure."""

import re
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")


def test_the_readme_python_example_runs_as_written(root, monkeypatch, tmp_path):
    readme = (root / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, flags=re.S)
    assert len(blocks) == 1, "the README has one Python example"
    example = blocks[0]
    assert len([l for l in example.splitlines() if l.strip() and not l.startswith("#")]) <= 6
    monkeypatch.chdir(root)
    scope = {}
    exec(compile(example, "README.md", "exec"), scope)
    points = scope["res"].points
    assert len(points) == 2000 and set(points["law"].astype(str)) == {"hertz", "cubic"}
    assert scope["ds"]["y_half_p2p_um"].attrs["units"] == "um"
    p = scope["p"]
    assert p.row["law"] == "cubic" and abs(p.row["speed_rad_s"] - 700) < 15 and len(p.poincare) > 0


def test_the_fig9_example_draws_its_figure(root, tmp_path):
    out = tmp_path / "fig9.png"
    done = subprocess.run(
        [sys.executable, "python/examples/fig9_clearance.py", "--speed-steps", "12", "--backend", "cpu", "--out", str(out)],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    assert "wrote" in done.stdout and "from 192 points" in done.stdout
    import matplotlib.image as mpimg

    image = mpimg.imread(out)
    assert image.shape[0] > 400 and image.shape[1] > 1000
    # Not blank: curves in four colours on white.
    assert (image[..., :3].std(axis=(0, 1)) > 0.02).all()
