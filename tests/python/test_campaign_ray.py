"""Issue 14: the same campaign, sharded into Ray tasks on a local head (2 CPUs,
no network), gives the same rows, bit for bit, as the rayon run."""

import csv
import subprocess
import sys

from conftest import RFTCA, ROOT

SPEC = """
name = "ray_small"
duration = 6.0
seeds = [2]
scenarios = ["paper", "manoeuvres"]
allocators = ["rftca", "pinv"]
[faults]
onsets = [2.0]
damage = [{ surface = 7, eff = [0.3] }]
stuck = [{ surface = 2, deg = -10.0 }]
[theta]
sphere = 2
worst = true
seed = 9
[criteria]
max_rms_ratio = 2.0
alpha_bound = 15.0
beta_bound = 5.0
max_saturation_s = 5.0
"""


def lines(path):
    with open(path, newline="") as f:
        head, *rows = f.read().splitlines()
    return head, rows


def test_ray_shards_give_the_rayon_rows_bit_for_bit(tmp_path):
    spec = tmp_path / "ray_small.toml"
    spec.write_text(SPEC)
    rayon_out = tmp_path / "rayon"
    subprocess.run([str(RFTCA), "campaign", str(spec), "--out", str(rayon_out)], check=True, capture_output=True)
    ray_out = tmp_path / "ray"
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "campaign_ray.py"), str(spec), "--out", str(ray_out),
                        "--shards", "3", "--num-cpus", "2"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    head_a, rows_a = lines(rayon_out / "rows.csv")
    head_b, rows_b = lines(ray_out / "rows.csv")
    assert head_a == head_b
    # 2 fault sets × 4 θ (nominal, 2 on the sphere, worst) × 2 scenarios × 2 allocators.
    assert len(rows_a) == 32
    # Every shard ran a third of the cases; the gathered table is sorted by index.
    shards = sorted((ray_out / "shards").glob("shard_*.csv"))
    assert len(shards) == 3 and all(len(lines(s)[1]) in (10, 11) for s in shards)
    index = [int(row.split(",")[0]) for row in rows_b]
    assert index == sorted(index) == list(range(32))
    # The rayon table is in completion order: the same lines, byte for byte.
    assert sorted(rows_a) == sorted(rows_b)
    # And the same verdict.
    assert (rayon_out / "summary.md").read_text().split("## Verdict")[1] == \
        (ray_out / "summary.md").read_text().split("## Verdict")[1]
    with open(ray_out / "rows.csv") as f:
        assert all(r["error"] == "" for r in csv.DictReader(f))
