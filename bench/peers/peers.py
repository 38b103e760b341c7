"""Runs the peers and rlbook on the same workloads, interleaved, and prints the side-by-side table.

Called by run.sh once the virtual environments and rlbook's release binary exist; standard
library only, so it runs under any Python 3. Each repeat r (seed r) runs, one after the other:

1. SB3's PPO on Pendulum-v1 with rl-zoo's hyperparameters (sb3_pendulum.py), then rlbook's
   `train ppo --env pendulum`; each trained policy then evaluated on 10 deterministic episodes;
2. gymnasium's CartPole-v1, Pendulum-v1 and Acrobot-v1 under random actions (gym_envs.py), then
   `rlbook bench envs`;
3. CleanRL's ppo.py (cleanrl 0.4.8, unmodified, `python -m cleanrl.ppo`) on CartPole-v1 with one
   torch thread, then rlbook's `train ppo --env cartpole`, then ppo.py with two torch threads.

Wall time is the training process's, measured from outside in the same way for every program
(interpreter start and imports included; evaluation excluded). Every figure in the table is the
median over the repeats.
"""

import argparse
import datetime
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

FULL = {"cartpole_steps": 500_000, "pendulum_steps": 100_000, "gym_steps": 100_000}
# Smallest budgets that still make several updates: CartPole's batch is 4 × 128 = 512 steps,
# Pendulum's 4 × 1024 = 4096.
QUICK = {"cartpole_steps": 8_192, "pendulum_steps": 8_192, "gym_steps": 10_000}

# Both programs' "final return" on CartPole: the mean of the episodes that ended within the last
# five updates (rlbook's PpoRun::final_return); CleanRL's batch is 4 envs × 128 steps.
CARTPOLE_BATCH = 512
LAST_UPDATES = 5
EVAL_EPISODES = 10
ENV_IDS = ("CartPole-v1", "Pendulum-v1", "Acrobot-v1")


def machine():
    """CPU model, cores and memory, from /proc where there is one."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = ""
    try:
        kb = int(Path("/proc/meminfo").read_text().split()[1])
        mem = f", {kb / 2**20:.0f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    return f"{model}, {os.cpu_count()} cores{mem}, {platform.system()} {platform.machine()}"


def load():
    """The 1-, 5- and 15-minute load averages."""
    return [round(x, 2) for x in os.getloadavg()]


def timed(cmd, log, env=None, cwd=None):
    """Runs `cmd`, its output into `log`; returns (wall seconds, output). Fails loudly."""
    start = time.perf_counter()
    with open(log, "w") as f:
        p = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, env=env, cwd=cwd)
    wall = time.perf_counter() - start
    out = Path(log).read_text()
    if p.returncode != 0:
        tail = "\n".join(out.splitlines()[-20:])
        sys.exit(f"peers: {' '.join(map(str, cmd))} exited with {p.returncode}; "
                 f"the end of {log}:\n{tail}")
    return wall, out


def torch_env(threads):
    """The environment that gives torch `threads` intra-op threads (its documented default is
    OMP_NUM_THREADS when set), with no GPU even where there is one, and output unbuffered so
    that a run's log can be watched."""
    env = dict(os.environ)
    env.update(OMP_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads), CUDA_VISIBLE_DEVICES="",
               PYTHONUNBUFFERED="1")
    return env


def cleanrl_final_return(out, total_steps):
    """Mean of the episodic returns ppo.py printed during its last five updates."""
    used = total_steps // CARTPOLE_BATCH * CARTPOLE_BATCH
    since = used - LAST_UPDATES * CARTPOLE_BATCH
    found = re.findall(r"global_step=(\d+), episode_reward=\[?([-0-9.eE+]+)", out)
    last = [float(r) for s, r in found if int(s) > since]
    return statistics.fmean(last) if last else float("nan")


def run_cleanrl(a, seed, threads, work):
    d = work / f"cleanrl-t{threads}-seed{seed}"
    d.mkdir(parents=True, exist_ok=True)
    cmd = [a.cleanrl_python, "-m", "cleanrl.ppo", "--gym-id", "CartPole-v1",
           "--total-timesteps", str(a.budget["cartpole_steps"]), "--learning-rate", "2.5e-4",
           "--seed", str(seed), "--cuda", "False"]
    wall, out = timed(cmd, d / "log.txt", env=torch_env(threads), cwd=d)
    return {"wall_s": wall, "return": cleanrl_final_return(out, a.budget["cartpole_steps"])}


def run_rlbook_ppo(a, env, steps, seed, work, evaluate):
    d = work / f"rlbook-{env}-seed{seed}"
    cmd = [a.rlbook, "train", "ppo", "--env", env, "--steps", str(steps), "--seed", str(seed),
           "--precision", a.rlbook_precision, "--out", str(d)]
    wall, _ = timed(cmd, work / f"rlbook-{env}-seed{seed}.log")
    summary = json.loads((d / "summary.json").read_text())
    r = {"wall_s": wall, "train_s": summary["wall_s"], "return": summary["final_return"]}
    if evaluate:
        _, out = timed([a.rlbook, "eval", str(d), "--episodes", str(EVAL_EPISODES),
                        "--deterministic", "--seed", str(1000 + seed)],
                       work / f"rlbook-{env}-seed{seed}-eval.log")
        r["eval_return"] = float(re.search(r"return (-?[0-9.]+) ±", out).group(1))
    return r


def run_sb3(a, seed, work):
    d = work / f"sb3-pendulum-seed{seed}"
    d.mkdir(parents=True, exist_ok=True)
    model = d / "model.zip"
    script = str(HERE / "sb3_pendulum.py")
    wall, out = timed([a.sb3_python, script, "train", "--seed", str(seed),
                       "--steps", str(a.budget["pendulum_steps"]), "--threads", str(a.sb3_threads),
                       "--sde", str(a.sb3_sde), "--model", str(model)],
                      d / "train.log", env=torch_env(a.sb3_threads))
    learn = json.loads(out.strip().splitlines()[-1])
    _, out = timed([a.sb3_python, script, "eval", "--model", str(model),
                    "--episodes", str(EVAL_EPISODES), "--seed", str(1000 + seed)],
                   d / "eval.log", env=torch_env(a.sb3_threads))
    ev = json.loads(out.strip().splitlines()[-1])
    return {"wall_s": wall, "train_s": learn["learn_s"], "eval_return": ev["eval_return"]}


def run_gym_envs(a, work):
    _, out = timed([a.sb3_python, str(HERE / "gym_envs.py"), "--steps", str(a.budget["gym_steps"])],
                   work / "gymnasium-envs.log", env=torch_env(1))
    return json.loads(out.strip().splitlines()[-1])


def run_rlbook_envs(a, work):
    """The "one env, one core" column of `rlbook bench envs` for the three classic envs."""
    _, out = timed([a.rlbook, "bench", "envs"], work / "rlbook-bench-envs.log")
    rates = {}
    for line in out.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells and cells[0] in ENV_IDS:
            rates[cells[0]] = float(cells[1])
    return rates


def med(runs, key):
    return statistics.median(r[key] for r in runs)


def table(res):
    """The side-by-side table, in Markdown, of the workloads measured so far."""
    runs = res["runs"]
    rows = [
        "| workload | peer | peer wall (s) | rlbook wall (s) | peer / rlbook | peer return "
        "| rlbook return | peer training alone (s) | rlbook training alone (s) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]

    def row(workload, peer, p, r, ret):
        # "training alone": the time the program itself reports for its training loop, without
        # start-up and imports; ppo.py, run unmodified, reports none.
        alone = f"{med(p, 'train_s'):.1f}" if "train_s" in p[0] else "—"
        rows.append(f"| {workload} | {peer} | {med(p, 'wall_s'):.1f} | {med(r, 'wall_s'):.1f} | "
                    f"{med(p, 'wall_s') / med(r, 'wall_s'):.1f}× | {med(p, ret):.1f} | "
                    f"{med(r, ret):.1f} | {alone} | {med(r, 'train_s'):.1f} |")

    cp = f"CartPole-v1, {res['budget']['cartpole_steps'] // 1000}k steps"
    for threads in (1, 2):
        if runs[f"cleanrl_t{threads}"] and runs["rlbook_cartpole"]:
            row(cp, f"CleanRL ppo.py, {threads} torch thread{'s' if threads > 1 else ''}",
                runs[f"cleanrl_t{threads}"], runs["rlbook_cartpole"], "return")
    if runs["sb3_pendulum"] and runs["rlbook_pendulum"]:
        sde = "gSDE" if res["sb3_sde"] else "no gSDE"
        row(f"Pendulum-v1, {res['budget']['pendulum_steps'] // 1000}k steps",
            f"SB3 PPO, rl-zoo settings ({sde}), {res['sb3_threads']} torch thread"
            f"{'s' if res['sb3_threads'] > 1 else ''}",
            runs["sb3_pendulum"], runs["rlbook_pendulum"], "eval_return")
    if runs["gymnasium_envs"] and runs["rlbook_envs"]:
        rows += [
            "",
            "| env, random actions, one env | gymnasium (steps/s) | rlbook (steps/s) | rlbook / gymnasium |",
            "|---|---:|---:|---:|",
        ]
        for i in ENV_IDS:
            g = statistics.median(r[i] for r in runs["gymnasium_envs"])
            b = statistics.median(r[i] for r in runs["rlbook_envs"])
            rows.append(f"| {i} | {g:.2e} | {b:.2e} | {b / g:.0f}× |")
    return "\n".join(rows)


def report(res):
    """The conditions and the table."""
    n = {len(v) for v in res["runs"].values()}
    print(f"date (UTC): {res['date_utc']}; machine: {res['machine']}")
    print(f"load average (1, 5, 15 min) before: {res['load_before']}, "
          f"after: {res.get('load_after', '—')}; repeats done per workload: "
          f"{'/'.join(map(str, sorted(n)))} of {res['repeats']}, medians; rlbook's PPO networks "
          f"in {res.get('rlbook_precision', 'f64')}"
          + (f"; whole run {res['total_s']:.0f} s" if "total_s" in res else ""))
    print()
    print(table(res))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rlbook", help="rlbook's release binary")
    p.add_argument("--cleanrl-python", help="the CleanRL venv's python")
    p.add_argument("--sb3-python", help="the SB3 venv's python")
    p.add_argument("--work", help="folder for the runs' logs and outputs")
    p.add_argument("--table", metavar="RESULTS_JSON",
                   help="only print the table of a results.json (also of a run cut short)")
    p.add_argument("--repeats", type=int, help="repeats r = 1..N, seed r each (default 3; 1 with --quick)")
    p.add_argument("--quick", action="store_true", help="small budgets, for a smoke run")
    p.add_argument("--sb3-threads", type=int, default=1,
                   help="SB3's torch threads (default 1: on these 64-wide networks a second "
                        "thread mostly waits at the barrier of each small operation)")
    p.add_argument("--sb3-sde", type=int, choices=(0, 1), default=1,
                   help="1: gSDE as in rl-zoo's ppo.yml; 0: a state-independent Gaussian, as rlbook")
    p.add_argument("--rlbook-precision", choices=("f32", "f64"), default="f32",
                   help="the precision of rlbook's PPO networks (default f32, the precision "
                        "CleanRL and SB3 compute in; f64 is rlbook's default elsewhere)")
    a = p.parse_args()
    if a.table:
        report(json.loads(Path(a.table).read_text()))
        return
    if a.repeats is None:
        a.repeats = 1 if a.quick else 3
    if a.repeats < 1:
        sys.exit(f"peers: --repeats {a.repeats}: must be at least 1")
    for flag in ("rlbook", "cleanrl_python", "sb3_python", "work"):
        if getattr(a, flag) is None:
            sys.exit(f"peers: --{flag.replace('_', '-')} is required (run.sh passes it)")
    a.budget = QUICK if a.quick else FULL
    work = Path(a.work).resolve()
    work.mkdir(parents=True, exist_ok=True)

    res = {
        "date_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M"),
        "machine": machine(), "load_before": load(), "budget": a.budget,
        "repeats": a.repeats, "sb3_threads": a.sb3_threads, "sb3_sde": a.sb3_sde,
        "rlbook_precision": a.rlbook_precision,
        "runs": {k: [] for k in ("cleanrl_t1", "rlbook_cartpole", "cleanrl_t2", "sb3_pendulum",
                                 "rlbook_pendulum", "gymnasium_envs", "rlbook_envs")},
    }
    start = time.perf_counter()
    for seed in range(1, a.repeats + 1):
        # The cheapest pairs first, so that a run cut short has compared the most workloads.
        steps = [
            ("sb3_pendulum", lambda: run_sb3(a, seed, work)),
            ("rlbook_pendulum", lambda: run_rlbook_ppo(
                a, "pendulum", a.budget["pendulum_steps"], seed, work, evaluate=True)),
            ("gymnasium_envs", lambda: run_gym_envs(a, work)),
            ("rlbook_envs", lambda: run_rlbook_envs(a, work)),
            ("cleanrl_t1", lambda: run_cleanrl(a, seed, 1, work)),
            ("rlbook_cartpole", lambda: run_rlbook_ppo(
                a, "cartpole", a.budget["cartpole_steps"], seed, work, evaluate=False)),
            ("cleanrl_t2", lambda: run_cleanrl(a, seed, 2, work)),
        ]
        for name, run in steps:
            r = run()
            res["runs"][name].append(r)
            print(f"repeat {seed}/{a.repeats} {name}: "
                  + ", ".join(f"{k} {v:.4g}" for k, v in r.items()), flush=True)
            # Written after every run, so that an interrupted run keeps what it measured.
            res["load_after"] = load()
            (work / "results.json").write_text(json.dumps(res, indent=1) + "\n")
    res["total_s"] = time.perf_counter() - start
    (work / "results.json").write_text(json.dumps(res, indent=1) + "\n")

    print()
    report(res)
    print()
    print(f"every run: {work / 'results.json'}")


if __name__ == "__main__":
    main()
