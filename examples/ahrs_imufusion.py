#!/usr/bin/env python3
"""The haltere gyro in an AHRS that someone else wrote: xioTechnologies'
Fusion (PyPI `imufusion`), fed from rclpy during flights of the whole graph.

For each arena this script
  1. starts an rclpy node on the graph's domain that subscribes, with the
     lockstep QoS (reliable, transient-local, keep-last 1000), to
       /haltere/imu     the haltere gyro (angular_velocity, body FLU, rad/s),
       /fly/imu/truth   the plant's true rates and specific force (FLU, m/s^2,
                        REP-145: gravity's reaction included, +9.81 z at rest),
       /fly/odom        the true attitude (body FLU -> world ENU);
  2. flies `haltere fly --graph --seed N` (the five nodes in lockstep);
  3. runs three Fusion AHRS instances with the same settings, at the 1 kHz
     of /fly/imu/truth, on the same accelerometer (truth specific force / g)
     and three gyros (deg/s):
       haltere  the latest /haltere/imu sample stamped at or before the step
                (zero-order hold; zero before the first stroke cycle),
       truth    /fly/imu/truth angular_velocity,
       mems     truth + white noise of DENSITY deg/s/sqrt(Hz) (sigma per
                sample = density * sqrt(1 kHz): angle random walk = density)
                + a constant BIAS deg/s on each axis (seeded RNG);
  4. compares each AHRS's roll and pitch with the odometry's (ZYX Euler
     angles of body FLU -> world ENU, the same formula for both; Fusion runs
     in its ENU convention, so both quaternions are body -> ENU).

Writes OUT/ahrs.json (every number), OUT/ahrs_table.md and, when matplotlib
is in the venv, OUT/ahrs_ARENA.png (roll and pitch against the truth).

Run from the repository root after `cargo build --release` and
`scripts/setup_python.sh`:

    source scripts/ros_env.sh
    .venv/bin/python examples/ahrs_imufusion.py --arenas 3 7 8 --out out/ahrs

See docs/ahrs.md for what the settings mean and the measured numbers.
"""

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import imufusion
import numpy as np

STANDARD_GRAVITY = 9.80665  # m/s^2, the plant's g (haltere_frames)
IMU_RATE_HZ = 1000.0  # /fly/imu/truth: one message per 1 ms exchange step
GYROS = ("haltere", "truth", "mems")


def parse_args(argv=None):
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--arenas", type=int, nargs="+", default=[3, 7, 8],
                   help="random arena seeds (haltere fly --seed); 3, 7, 8 have 14-23 saccades")
    p.add_argument("--duration", type=float, default=None,
                   help="longest flight, s (default: the scenario's)")
    p.add_argument("--decoder", default="calibrated",
                   choices=["campaniform", "midstroke", "demod", "calibrated"],
                   help="rate decoder behind /haltere/imu (haltere fly --decoder)")
    p.add_argument("--rate-feedback", default="haltere", choices=["haltere", "truth"],
                   help="what the controller damps with (the AHRS reads /haltere/imu either way)")
    p.add_argument("--domain-id", type=int, default=200, help="ROS domain of the flights")
    p.add_argument("--haltere", default="target/release/haltere", help="the haltere binary")
    p.add_argument("--config", default=None,
                   help="simulation config YAML passed to `haltere fly --config` (e.g. a behaviour preset)")
    p.add_argument("--out", default="out/ahrs", help="output directory")
    p.add_argument("--gain", type=float, default=0.5, help="Fusion gain (its documented default)")
    p.add_argument("--acceleration-rejection", type=float, default=10.0,
                   help="Fusion acceleration rejection threshold, deg (documented typical value)")
    p.add_argument("--rejection-timeout", type=float, default=5.0,
                   help="Fusion acceleration recovery trigger timeout, s (documented typical value)")
    p.add_argument("--sample-rate", type=float, default=IMU_RATE_HZ,
                   help="Fusion sample_rate, Hz: must be the rate the AHRS is fed at (1 kHz here; "
                        "Fusion's own default, 100 Hz, integrates every rate ten times over)")
    p.add_argument("--gyroscope-range", type=float, default=2000.0,
                   help="Fusion gyroscope range, deg/s (overrange restarts the AHRS)")
    p.add_argument("--startup", choices=["accelerometer", "fusion"], default="accelerometer",
                   help="accelerometer: start each AHRS level with the first accelerometer sample "
                        "(the fly stands still on the floor at step 0) and skip_startup, as Fusion "
                        "documents for a known initial orientation; fusion: Fusion's own 3 s start-up "
                        "ramp from identity (the fly takes off at 10 ms, during it)")
    p.add_argument("--mems-density", type=float, default=0.014,
                   help="MEMS gyro noise density, deg/s/sqrt(Hz) (BMI088)")
    p.add_argument("--mems-bias", type=float, default=0.5, help="MEMS gyro bias per axis, deg/s")
    p.add_argument("--mems-seed", type=int, default=1, help="seed of the MEMS noise")
    p.add_argument("--reuse", metavar="DIR", default=None,
                   help="do not fly: read DIR/arena_N/ahrs_input.npz, the recording of an earlier "
                        "run with --out DIR (to try other AHRS settings on the same flights)")
    p.add_argument("--no-plot", action="store_true", help="do not write the PNG figures")
    p.add_argument("--timeout", type=float, default=300.0, help="longest wall time per flight, s")
    return p.parse_args(argv)


# ---------------------------------------------------------------- collection

def stamp_ns(s):
    return s.sec * 1_000_000_000 + s.nanosec


def collect(seed, args, arena_dir):
    """Fly arena SEED over the graph and record the three topics with rclpy."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu

    got = {"truth": [], "odom": [], "haltere": []}

    def on_truth(m):
        w, a = m.angular_velocity, m.linear_acceleration
        got["truth"].append((stamp_ns(m.header.stamp), w.x, w.y, w.z, a.x, a.y, a.z))

    def on_odom(m):
        q = m.pose.pose.orientation
        got["odom"].append((stamp_ns(m.header.stamp), q.w, q.x, q.y, q.z))

    def on_haltere(m):
        w = m.angular_velocity
        got["haltere"].append((stamp_ns(m.header.stamp), w.x, w.y, w.z))

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=args.domain_id)
    node = rclpy.create_node("ahrs_imufusion", context=ctx)
    # The lockstep writers' QoS: reliable, transient-local, keep-last 1000, so
    # step 0 reaches us even if we match after the plant sent it, and a
    # reliable reader is never overwritten (the writer waits for it).
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(Imu, "/fly/imu/truth", on_truth, qos)
    node.create_subscription(Odometry, "/fly/odom", on_odom, qos)
    node.create_subscription(Imu, "/haltere/imu", on_haltere, qos)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)

    cmd = [args.haltere, "fly", "--graph", "--seed", str(seed), "--domain-id",
           str(args.domain_id), "--decoder", args.decoder, "--rate-feedback",
           args.rate_feedback, "--out", str(arena_dir / "flight")]
    if args.duration is not None:
        cmd += ["--duration", str(args.duration)]
    if args.config is not None:
        cmd += ["--config", args.config]
    log = open(arena_dir / "haltere_fly.log", "w")
    fly = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    t0 = time.monotonic()
    try:
        while fly.poll() is None:
            executor.spin_once(timeout_sec=0.01)
            if time.monotonic() - t0 > args.timeout:
                fly.kill()
                raise SystemExit(f"arena {seed}: the flight took longer than {args.timeout} s")
        # Drain what is still on its way (the writers are gone, their
        # samples are in our reader already or lost).
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
    finally:
        if fly.poll() is None:
            fly.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        log.close()
    wall = time.monotonic() - t0
    if fly.returncode != 0:
        raise SystemExit(f"arena {seed}: `{' '.join(cmd)}` exited with {fly.returncode}; "
                         f"see {arena_dir / 'haltere_fly.log'}")
    data = {k: np.array(sorted(v), dtype=float).reshape(-1, {"truth": 7, "odom": 5, "haltere": 4}[k])
            for k, v in got.items()}
    np.savez(arena_dir / "ahrs_input.npz", **data)
    print(f"arena {seed}: flown in {wall:.1f} s wall; {len(data['truth'])} truth Imu, "
          f"{len(data['odom'])} odometry, {len(data['haltere'])} /haltere/imu", flush=True)
    return data


# ------------------------------------------------------------------ analysis

def roll_pitch_deg(q):
    """ZYX Euler roll and pitch (deg) of body -> world quaternions (N x 4, w first).

    The same formula for the truth and the AHRS (imufusion.quaternion_to_euler
    uses it too); with a z-up world (ENU) and body FLU, roll > 0 lifts the left
    side, pitch > 0 lowers the nose.
    """
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    return np.degrees(roll), np.degrees(pitch)


def wrap_deg(a):
    return (a + 180.0) % 360.0 - 180.0


def align(data):
    """One row per 1 kHz exchange step k: truth Imu, odometry and the held haltere rate."""
    truth, odom, hal = data["truth"], data["odom"], data["haltere"]
    if len(truth) == 0 or len(odom) == 0:
        raise SystemExit("no /fly/imu/truth or /fly/odom received: is the graph on this domain?")
    steps = np.rint(truth[:, 0] / 1e6).astype(np.int64)
    n = int(steps[-1]) + 1
    missing_truth = n - len(np.unique(steps))
    osteps = np.rint(odom[:, 0] / 1e6).astype(np.int64)
    missing_odom = n - len(np.intersect1d(np.unique(osteps), steps))
    # Keep the steps that have both (normally all of them).
    common, it, io = np.intersect1d(steps, osteps, return_indices=True)
    truth, odom = truth[it], odom[io]
    t_ns = truth[:, 0]
    # Zero-order hold of the haltere gyro: the latest sample stamped <= t_k.
    hal_rates = np.zeros((len(t_ns), 3))
    if len(hal):
        idx = np.searchsorted(hal[:, 0], t_ns, side="right") - 1
        ok = idx >= 0
        hal_rates[ok] = hal[idx[ok], 1:4]
    return {
        "step": common,
        "t_s": t_ns * 1e-9,
        "gyro_truth": truth[:, 1:4],
        "acc": truth[:, 4:7],
        "gyro_haltere": hal_rates,
        "q_truth": odom[:, 1:5],
        "missing_truth": int(missing_truth),
        "missing_odom": int(missing_odom),
        "haltere_samples": int(len(hal)),
    }


def fusion_settings(args):
    return imufusion.AhrsSettings(
        sample_rate=args.sample_rate,
        convention=imufusion.CONVENTION_ENU,
        gain=args.gain,
        gyroscope_range=args.gyroscope_range,
        acceleration_rejection=args.acceleration_rejection,
        magnetic_rejection=0.0,
        rejection_timeout=args.rejection_timeout,
    )


def level_from_accelerometer(acc):
    """Body -> world quaternion (w first, yaw 0) whose "up" is the specific force ACC.

    At rest the specific force is gravity's reaction, (-sin pitch,
    sin roll cos pitch, cos roll cos pitch) |g| in body FLU for ZYX angles.
    Yaw is unobservable without a magnetometer and does not enter roll and
    pitch, so it is set to zero.
    """
    ax, ay, az = acc
    roll = math.atan2(ay, az)
    pitch = math.atan2(-ax, math.hypot(ay, az))
    cr, sr, cp, sp = math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    return np.array([cr * cp, sr * cp, cr * sp, -sr * sp])


def run_ahrs(gyro_dps, acc_g, args):
    ahrs = imufusion.Ahrs()
    ahrs.set_settings(fusion_settings(args))
    if args.startup == "accelerometer":
        ahrs.set_quaternion(level_from_accelerometer(acc_g[0]))
        ahrs.skip_startup()
    q = np.empty((len(gyro_dps), 4))
    ignored = 0
    recovery = 0
    for k in range(len(gyro_dps)):
        ahrs.update_no_magnetometer(gyro_dps[k], acc_g[k])
        q[k] = ahrs.get_quaternion()
        s = ahrs.get_internal_states()
        ignored += bool(s.accelerometer_ignored)
        recovery += bool(ahrs.get_flags().acceleration_recovery)
    return q, ignored / len(gyro_dps), recovery / len(gyro_dps)


def mems_gyro(truth_dps, args, seed):
    rng = np.random.default_rng([args.mems_seed, seed])
    sigma = args.mems_density * math.sqrt(IMU_RATE_HZ)
    return truth_dps + rng.normal(0.0, sigma, truth_dps.shape) + args.mems_bias


def rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def analyse(seed, data, args):
    a = align(data)
    truth_dps = np.degrees(a["gyro_truth"])
    gyros = {
        "haltere": np.degrees(a["gyro_haltere"]),
        "truth": truth_dps,
        "mems": mems_gyro(truth_dps, args, seed),
    }
    acc_g = a["acc"] / STANDARD_GRAVITY
    roll_t, pitch_t = roll_pitch_deg(a["q_truth"])
    # How far the accelerometer is from gravity: the angle between the
    # measured specific force and the true "up" in the body frame.
    qt = a["q_truth"]
    w, x, y, z = qt[:, 0], qt[:, 1], qt[:, 2], qt[:, 3]
    up_body = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z], 1)
    cosang = np.sum(up_body * a["acc"], 1) / np.linalg.norm(a["acc"], axis=1)
    acc_tilt = np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0)))
    res = {
        "arena": seed,
        "steps": int(len(a["t_s"])),
        "flight_s": float(a["t_s"][-1]),
        "missing_truth_steps": a["missing_truth"],
        "missing_odom_steps": a["missing_odom"],
        "haltere_samples": a["haltere_samples"],
        "true_roll_range_deg": [float(roll_t.min()), float(roll_t.max())],
        "true_pitch_range_deg": [float(pitch_t.min()), float(pitch_t.max())],
        "accelerometer_off_gravity_deg": {
            "rms": rms(acc_tilt), "max": float(acc_tilt.max()),
            "fraction_above_rejection": float(np.mean(acc_tilt > args.acceleration_rejection)),
        },
        "gyro_error_rms_dps": {},
        "ahrs": {},
    }
    series = {"t": a["t_s"], "roll_true": roll_t, "pitch_true": pitch_t}
    for name in GYROS:
        g = gyros[name]
        res["gyro_error_rms_dps"][name] = [rms(g[:, i] - truth_dps[:, i]) for i in range(3)]
        q, ignored, recovery = run_ahrs(g, acc_g, args)
        r, p = roll_pitch_deg(q)
        er, ep = wrap_deg(r - roll_t), wrap_deg(p - pitch_t)
        res["ahrs"][name] = {
            "roll_rms_deg": rms(er), "pitch_rms_deg": rms(ep),
            "roll_pitch_rms_deg": rms(np.concatenate([er, ep])),
            "roll_max_deg": float(np.abs(er).max()), "pitch_max_deg": float(np.abs(ep).max()),
            "accelerometer_ignored_fraction": ignored,
            "acceleration_recovery_fraction": recovery,
            "sum_sq": float(np.sum(er * er) + np.sum(ep * ep)),
            "count": int(2 * len(er)),
        }
        series[f"roll_{name}"], series[f"pitch_{name}"] = r, p
    return res, series


def plot(seed, series, path):
    try:
        import matplotlib
    except ImportError:
        return False
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(10, 6))
    colours = {"haltere": "tab:blue", "truth": "tab:green", "mems": "tab:orange"}
    for ax, ang in zip(axes, ("roll", "pitch")):
        ax.plot(series["t"], series[f"{ang}_true"], "k", lw=2, label="true attitude")
        for name in GYROS:
            ax.plot(series["t"], series[f"{ang}_{name}"], colours[name], lw=1,
                    label=f"AHRS, {name} gyro")
        ax.set_ylabel(f"{ang} (deg)")
        ax.grid(alpha=0.3)
    axes[0].set_title(f"imufusion AHRS on arena {seed}: roll and pitch against the truth")
    axes[0].legend(loc="best", fontsize=8)
    axes[1].set_xlabel("sim time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def table(results, total, args):
    lines = [
        f"imufusion AHRS, gain {args.gain}, acceleration rejection {args.acceleration_rejection} deg, "
        f"rejection timeout {args.rejection_timeout} s, sample rate {args.sample_rate:.0f} Hz (fed at "
        f"{IMU_RATE_HZ:.0f} Hz), start-up {args.startup}; "
        f"decoder {args.decoder}; MEMS {args.mems_density} deg/s/sqrt(Hz) + {args.mems_bias} deg/s",
        "",
        "| arena | flight (s) | gyro | roll RMS (deg) | pitch RMS (deg) | roll+pitch RMS (deg) | accel ignored |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        for name in GYROS:
            h = r["ahrs"][name]
            lines.append(
                f"| {r['arena']} | {r['flight_s']:.2f} | {name} | {h['roll_rms_deg']:.3f} | "
                f"{h['pitch_rms_deg']:.3f} | {h['roll_pitch_rms_deg']:.3f} | "
                f"{100 * h['accelerometer_ignored_fraction']:.1f} % |")
    for name in GYROS:
        lines.append(f"| all | | {name} | | | {total[name]:.3f} | |")
    lines.append("")
    lines.append(f"haltere / MEMS = {total['haltere'] / total['mems']:.2f} (target <= 1.5)")
    return "\n".join(lines)


def main(argv=None):
    args = parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for seed in args.arenas:
        if args.reuse is not None:
            npz = Path(args.reuse) / f"arena_{seed}" / "ahrs_input.npz"
            if not npz.exists():
                raise SystemExit(f"--reuse: {npz} not found (fly arena {seed} with --out {args.reuse} first)")
            with np.load(npz) as f:
                data = {k: f[k] for k in f.files}
        else:
            arena_dir = out / f"arena_{seed}"
            arena_dir.mkdir(exist_ok=True)
            data = collect(seed, args, arena_dir)
        res, series = analyse(seed, data, args)
        results.append(res)
        if not args.no_plot:
            res["plot"] = str(out / f"ahrs_{seed}.png") if plot(seed, series, out / f"ahrs_{seed}.png") else None
    total = {}
    for name in GYROS:
        ss = sum(r["ahrs"][name]["sum_sq"] for r in results)
        n = sum(r["ahrs"][name]["count"] for r in results)
        total[name] = math.sqrt(ss / n)
    summary = {
        "settings": {k: v for k, v in vars(args).items() if k != "no_plot"},
        "fusion_version": getattr(imufusion, "__version__", None),
        "arenas": results,
        "roll_pitch_rms_deg": total,
        "haltere_over_mems": total["haltere"] / total["mems"],
    }
    (out / "ahrs.json").write_text(json.dumps(summary, indent=1))
    text = table(results, total, args)
    (out / "ahrs_table.md").write_text(text + "\n")
    print(text, flush=True)


if __name__ == "__main__":
    main()
