"""phi and Z of tests/scenes/small.toml deposited by the yadelib of another checkout, per seed: the
before/after check of a change that should not change the physics (the insertion order of
``yadelib.locality``, reports/scale/README.md).  Runs ``Deposition`` of the code under ROOT for
each seed into OUT/small-s<seed>, prints and writes OUT/order_check.json.  Run:

    nice -n 10 /usr/bin/python3 benchmarks/order_check.py /work/main results/order_before 1 2 3
    nice -n 10 /usr/bin/python3 benchmarks/order_check.py . results/order_after 1 2 3
"""
import json
import os
import sys

if __name__ == "__main__":
    root, out = os.path.abspath(sys.argv[1]), sys.argv[2]
    sys.path.insert(0, root)
    from analysis.measure import measure
    from yadelib.config import load_scene
    from yadelib.deposition import Deposition

    recs = []
    for seed in map(int, sys.argv[3:]):
        scene = load_scene(os.path.join(root, "tests", "scenes", "small.toml")).with_overrides({"seed": seed})
        bed = Deposition(scene, os.path.join(out, f"small-s{seed}"), progress=False).run()
        m = measure(bed)
        recs.append({"seed": seed, "status": bed.status, "phi": m["packing_fraction"], "Z": m["coordination_number_mean"],
                     "cpu_s": bed.provenance["cpu_time_s"], "steps": bed.provenance["steps"]})
        print(json.dumps(recs[-1]), flush=True)
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "order_check.json"), "w") as fh:
        json.dump({"root": root, "beds": recs}, fh, indent=1)
