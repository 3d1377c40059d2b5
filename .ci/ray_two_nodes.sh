#!/usr/bin/env bash
# A two-node Ray cluster on one machine (`ray start --head` and a second `ray start --address`, 1 CPU each,
# separate temp dirs), a sweep submitted to it with --address, its two trials placed one on each node (their
# attempts.json name the node), and the cluster stopped at the end, whatever happens. `ray stop --force` stops
# every Ray process of this user on the machine: run it where no other Ray is wanted (CI's fresh machine).
set -euo pipefail
work=$(mktemp -d)
port=6399
cleanup() {
  status=$?
  if [ $status -ne 0 ]; then tail -n 20 "$work"/*.log 2>/dev/null || true; fi  # what failed, before it goes
  ray stop --force > /dev/null 2>&1 || true
  rm -rf "$work"
}
trap cleanup EXIT
export OMP_NUM_THREADS=1 RAY_USAGE_STATS_ENABLED=0
ray start --head --num-cpus 1 --port $port --temp-dir "$work/head" --include-dashboard=false > "$work/head.log" 2>&1
ray start --address 127.0.0.1:$port --num-cpus 1 --temp-dir "$work/node2" > "$work/node2.log" 2>&1
cat > "$work/tiny.toml" <<'TOML'
env_id = "mjrisk/OneObstacle-Point-v0"
algo = "risk_sac"
epochs = 3
steps_per_epoch = 40
updates_per_epoch = 10
warmup_steps = 40
batch_size = 32
hidden = [16, 16]
checkpoint_every = 1
TOML
mjrisk sweep "$work/tiny.toml" --grid lambda_er=10,30 --seeds 0 --out "$work/sweep" --address 127.0.0.1:$port \
  > "$work/sweep.log" 2>&1
python - "$work/sweep" <<'PY'
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
nodes = {json.loads(p.read_text())[-1]["node_id"] for p in out.glob("trials/*/attempts.json")}
rows = (out / "sweep.csv").read_text().splitlines()
assert len(rows) == 3, rows
assert len(nodes) == 2, f"the trials ran on {len(nodes)} node(s), not on both: {nodes}"
print(f"two-node sweep: 2 trials on nodes {sorted(n[:8] for n in nodes)}; sweep.csv has {len(rows) - 1} rows")
PY
