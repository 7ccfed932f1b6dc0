"""The partitioned compile on a cluster started by hand, as a user with a cluster would run it: one
`dask scheduler` and 2 `dask worker` processes joined to it (each its own command), then
`mesocircuit compile ... --partitions P --scheduler tcp://127.0.0.1:PORT` and the same run with the
address in MESOCIRCUIT_SCHEDULER instead of the flag. Records each run's wall time, the peak RSS of
every process (the scheduler and the workers through run_on_scheduler / client.run, each reading its
own getrusage; the client's own at exit), the tasks the scheduler ran (the proof the runs used this
cluster, not a local one) and the compile's report, into benchmarks/results/<name>.txt.

    PYTHONPATH=. python benchmarks/dask_cli_cluster.py --nodes 10000 --partitions 16
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

RING = ["--plant", "ring", "--spectral-radius", "1.8", "--actuated", "even", "--locality", "2", "--comm-speed", "1"]
# the CLI in a child that prints its own peak RSS at exit (the client's figure)
CLIENT = ("import resource, sys\nfrom mesocircuit.cli import main\nrc = main(sys.argv[1:])\n"
          "print(f'client peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB')\n"
          "sys.exit(rc)\n")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rss_mib(dask_worker=None, dask_scheduler=None) -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _prefixes(dask_scheduler=None) -> dict:
    """Tasks the scheduler has run to a result, per task name prefix (solve_task, compile_part, ...; scattered
    data, which no worker computes, left out)."""
    return {name: int(p.state_counts.get("processing", 0)) for name, p in dask_scheduler.task_prefixes.items()
            if p.state_counts.get("processing", 0)}


def _compile(args, address: str, how: str) -> tuple[float, str]:
    env = dict(os.environ)
    cmd = [sys.executable, "-c", CLIENT, "compile", "--nodes", str(args.nodes), *RING, "--partitions",
           str(args.partitions)]
    if how == "flag":
        cmd += ["--scheduler", address]
        env.pop("MESOCIRCUIT_SCHEDULER", None)
    else:
        env["MESOCIRCUIT_SCHEDULER"] = address
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"compile ({how}) failed with {done.returncode}:\n{done.stdout}\n{done.stderr}")
    return wall, done.stdout


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=10_000)
    ap.add_argument("--partitions", type=int, default=16)
    ap.add_argument("--memory-limit", default="6GiB")
    ap.add_argument("--name", default="dask_cli_cluster")
    args = ap.parse_args(argv)
    from dask.distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask = str(Path(sys.executable).with_name("dask"))
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    lines = []
    try:
        time.sleep(2.0)
        for _ in range(2):
            procs.append(subprocess.Popen([dask, "worker", address, "--nworkers", "1", "--nthreads", "1",
                                           "--memory-limit", args.memory_limit, "--no-dashboard"],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        client = Client(address, timeout="60s", set_as_default=False)
        client.wait_for_workers(2, timeout=120)
        workers = sorted(client.scheduler_info()["workers"])
        lines += [f"cluster    'dask scheduler' at {address} (pid {procs[0].pid}) and 2 'dask worker' processes "
                  f"(pids {procs[1].pid}, {procs[2].pid}; 1 thread, memory limit {args.memory_limit} each), "
                  f"started by hand: {', '.join(workers)}",
                  f"command    mesocircuit compile --nodes {args.nodes} {' '.join(RING)} --partitions {args.partitions} "
                  f"[--scheduler {address} | MESOCIRCUIT_SCHEDULER={address}]", ""]
        for how in ("flag", "environment"):
            before = client.run_on_scheduler(_prefixes)
            wall, report = _compile(args, address, how)
            after = client.run_on_scheduler(_prefixes)
            ran = {k: after.get(k, 0) - before.get(k, 0) for k in after if after.get(k, 0) != before.get(k, 0)}
            lines += [f"run ({'--scheduler' if how == 'flag' else 'MESOCIRCUIT_SCHEDULER'}): wall {wall:.1f} s "
                      f"(the whole command, start-up included)",
                      "  tasks the scheduler ran: " + ", ".join(f"{k} {v}" for k, v in sorted(ran.items())),
                      *("  | " + line for line in report.rstrip().splitlines())]
            if not ran:
                raise SystemExit("the scheduler ran no tasks: the compile did not use the cluster")
        rss = client.run(_rss_mib)
        lines += ["", f"peak RSS   scheduler {client.run_on_scheduler(_rss_mib):.0f} MiB; "
                  + "; ".join(f"worker {w} {v:.0f} MiB" for w, v in sorted(rss.items()))
                  + " (over both runs; each client's own is in its report above)"]
        client.close()
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
    machine = f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f} at the end"
    text = "\n".join([f"benchmarks/dask_cli_cluster.py --nodes {args.nodes} --partitions {args.partitions} "
                      f"({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {machine})", *lines]) + "\n"
    out = Path(__file__).parent / "results" / f"{args.name}.txt"
    out.write_text(text)
    print(text, end="")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
