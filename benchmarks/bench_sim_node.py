"""gear_sim_node through rclpy: CPU per gearbox in real time, as-fast-as-possible throughput, drops.

    . ./setup.bash && python benchmarks/bench_sim_node.py [--rt-seconds 60] [--afap-seconds 15]

Each figure runs the node executable (``gear_sim_node``, its own process) and a subscriber in a third
process (tests/integration/sim_subscriber.py: reliable, raw, first_sample from the CDR bytes, in an
EventsExecutor like gear_diag_node's):

- real time (``realtime: true``, default chunk 256): CPU of the node process (/proc utime + stime)
  in 5 s windows after streaming began, median, in % of one core; chunks dropped at the subscriber.
- as fast as possible (``realtime: false``): simulated seconds per wall second at the subscriber in
  1 s windows, median; dropped chunks; node and subscriber CPU; for chunk 256 with a depth-100
  (gear_stream.qos.DAQ) and a KEEP_ALL subscriber, a KEEP_ALL subscriber in rclpy's
  SingleThreadedExecutor (for comparison: its per-message cost then limits the rate), and chunk 2560.

Targets (issue 4): CPU <= 5 % of one core, throughput >= 50, 0 dropped. Total runtime ~2 min.
The machine is shared: figures vary with the other load (printed: the load average).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SUBSCRIBER = ROOT / "tests/integration/sim_subscriber.py"
TICK = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK  # utime, stime


def wait_line(proc: subprocess.Popen, want: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            raise RuntimeError(f"subscriber ended before printing {want!r}")
        if line.strip() == want:
            return
    raise RuntimeError(f"no {want!r} from the subscriber within {timeout_s} s")


def run(ns: str, seconds: float, node_params: list[str], sub_flags: list[str], cpu_window_s: float = 0.0) -> dict:
    """One node + one subscriber; returns the subscriber's stats and the node's CPU windows."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    sub = subprocess.Popen([sys.executable, str(SUBSCRIBER), ns, str(seconds), *sub_flags], stdout=subprocess.PIPE,
                           text=True, env=env)
    node = None
    try:
        wait_line(sub, "ready", 30)
        exe = shutil.which("gear_sim_node") or sys.exit("gear_sim_node not on PATH: . ./setup.bash first")
        args = [exe, "--ros-args", "-r", f"__ns:={ns}", "-p", "wait_for_subscribers:=1"]
        for p in node_params:
            args += ["-p", p]
        node = subprocess.Popen(args, env=env, stderr=subprocess.DEVNULL)
        wait_line(sub, "first", 60)
        windows = []
        t_start, c_node, c_sub = time.monotonic(), cpu_s(node.pid), cpu_s(sub.pid)
        if cpu_window_s > 0:
            t0 = t = time.monotonic()
            c = cpu_s(node.pid)
            while t - t0 + cpu_window_s < seconds - 0.5:
                time.sleep(cpu_window_s)
                t2, c2 = time.monotonic(), cpu_s(node.pid)
                windows.append(100.0 * (c2 - c) / (t2 - t))
                t, c = t2, c2
        else:
            time.sleep(max(0.0, seconds - 1.0))
        dt = time.monotonic() - t_start
        cpu = {"node": 100.0 * (cpu_s(node.pid) - c_node) / dt, "subscriber": 100.0 * (cpu_s(sub.pid) - c_sub) / dt}
        out = json.loads(sub.stdout.readline())
        sub.wait(timeout=30)
    finally:
        if node is not None:
            node.send_signal(signal.SIGINT)
            node.wait(timeout=20)
        if sub.poll() is None:
            sub.kill()
    out["cpu_windows"] = windows
    out["cpu"] = cpu
    return out


def summary(out: dict) -> tuple[int, int, float]:
    st = out["stats"]
    dropped = sum(s["missing"] for s in st.values())
    chunks = min(s["chunks"] for s in st.values())
    rate = statistics.median(st["accel"]["rate"]) if st["accel"]["rate"] else float("nan")
    return chunks, dropped, rate


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rt-seconds", type=float, default=60.0, help="real-time run length (default 60 s)")
    ap.add_argument("--afap-seconds", type=float, default=15.0, help="as-fast-as-possible run length (default 15 s)")
    a = ap.parse_args()
    print(f"load average before: {os.getloadavg()[0]:.2f} (2 shared cores)")

    out = run("/bench_rt", a.rt_seconds, ["realtime:=true"], [], cpu_window_s=5.0)
    chunks, dropped, rate = summary(out)
    w = out["cpu_windows"]
    print(f"realtime, chunk 256, {a.rt_seconds:g} s: node CPU median {statistics.median(w):.1f} % of one core "
          f"(5 s windows: {', '.join(f'{x:.1f}' for x in w)}); {chunks} chunks per channel, dropped {dropped}, "
          f"rate {rate:.3f} sim s/s  [target <= 5 %, 0 dropped]")

    for label, params, flags, secs in (
        ("chunk 256, depth-100 subscriber", ["realtime:=false"], [], a.afap_seconds),
        ("chunk 256, KEEP_ALL subscriber", ["realtime:=false"], ["--keep-all"], a.afap_seconds / 2),
        ("chunk 256, KEEP_ALL subscriber in a SingleThreadedExecutor", ["realtime:=false"],
         ["--keep-all", "--single-threaded"], a.afap_seconds / 2),
        ("chunk 2560, depth-100 subscriber", ["realtime:=false", "chunk_samples:=2560"], [], a.afap_seconds / 2),
    ):
        out = run("/bench_afap", secs, params, flags)
        chunks, dropped, rate = summary(out)
        r = out["stats"]["accel"]["rate"]
        print(f"as fast as possible, {label}, {secs:g} s: {rate:.1f} sim s per wall s (median of {len(r)} 1 s windows, "
              f"min {min(r):.1f}, max {max(r):.1f}); {chunks} chunks per channel, dropped {dropped}; CPU node "
              f"{out['cpu']['node']:.0f} %, subscriber {out['cpu']['subscriber']:.0f} %  [target >= 50, 0 dropped]")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
