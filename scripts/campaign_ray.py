#!/usr/bin/env python3
"""Scale a campaign out on Ray (issue 14): shard `rftca campaign SPEC` into Ray
tasks, each running `rftca campaign SPEC --shard I/N` on its own node, and
gather the rows into the same table (OUT/rows.csv, sorted by case index) and
the same summary, by `rftca campaign SPEC --gather`.

A case is a pure function of its parameters, so the gathered rows equal the
rayon run's bit for bit (tests/python/test_campaign_ray.py checks it).

Local: `scripts/campaign_ray.py campaigns/envelope.toml --shards 8 --num-cpus 2`.
Cluster: start a head (`ray start --head`) and workers (`ray start --address HEAD:6379`),
then `RAY_ADDRESS=HEAD:6379 scripts/campaign_ray.py SPEC --shards 64 --ship`:
`--ship` sends the rftca binary to the workers in the job's runtime_env
working_dir (the workers need the same OS and shared libraries).
"""

import argparse
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile

import ray

ROOT = pathlib.Path(__file__).resolve().parents[1]


@ray.remote(num_cpus=1)
def run_shard(spec_name, spec_text, shard, shards, binary):
    """Rows of shard `shard` of `shards`, as the CSV text `rftca campaign --shard` writes."""
    if not os.path.isabs(binary):
        # Shipped in the working_dir: Ray runs the task inside it.
        binary = os.path.abspath(binary)
    with tempfile.TemporaryDirectory() as d:
        spec = pathlib.Path(d) / spec_name
        spec.write_text(spec_text)
        out = pathlib.Path(d) / "out"
        subprocess.run([binary, "campaign", str(spec), "--out", str(out), "--shard", f"{shard}/{shards}",
                        "--jobs", "1"], check=True, capture_output=True)
        return (out / "rows.csv").read_text()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("spec", type=pathlib.Path)
    ap.add_argument("--out", type=pathlib.Path, help="output folder (default out/campaign_ray/NAME)")
    ap.add_argument("--shards", type=int, default=8)
    ap.add_argument("--rftca", default=str(ROOT / "target" / "release" / "rftca"), help="the rftca binary")
    ap.add_argument("--address", default=os.environ.get("RAY_ADDRESS"),
                    help="Ray cluster (default: RAY_ADDRESS, else a local head)")
    ap.add_argument("--num-cpus", type=int, default=None, help="CPUs of a local head")
    ap.add_argument("--ship", action="store_true",
                    help="send the rftca binary to the workers (runtime_env working_dir)")
    a = ap.parse_args(argv)
    if a.shards < 1:
        ap.error("--shards must be ≥ 1")
    spec_text = a.spec.read_text()
    out = a.out or ROOT / "out" / "campaign_ray" / a.spec.stem
    shard_dir = out / "shards"
    shard_dir.mkdir(parents=True, exist_ok=True)

    binary = str(pathlib.Path(a.rftca).resolve())
    runtime_env = None
    ship_dir = None
    if a.ship:
        ship_dir = tempfile.mkdtemp(prefix="rftca_ray_")
        shutil.copy2(binary, pathlib.Path(ship_dir) / "rftca")
        runtime_env = {"working_dir": ship_dir}
        binary = "rftca"
    if a.address:
        ray.init(address=a.address, runtime_env=runtime_env)
    else:
        ray.init(num_cpus=a.num_cpus, runtime_env=runtime_env, include_dashboard=False)
    try:
        tasks = [run_shard.remote(a.spec.name, spec_text, i, a.shards, binary) for i in range(a.shards)]
        files = []
        for i, text in enumerate(ray.get(tasks)):
            f = shard_dir / f"shard_{i}_of_{a.shards}.csv"
            f.write_text(text)
            files.append(str(f))
    finally:
        ray.shutdown()
        if ship_dir:
            shutil.rmtree(ship_dir, ignore_errors=True)
    # Gather: the shards' rows into OUT/rows.csv (by case index), then the summary.
    subprocess.run([str(pathlib.Path(a.rftca).resolve()), "campaign", str(a.spec), "--out", str(out),
                    "--gather", *files], check=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
