"""Teach the bimanual insertion through the app's own API, as a person at the page would.

Starts the real app in-process (no 3D view), records three space-mouse and three kinesthetic
demonstrations of the bimanual insertion by steering the bracket the way a user does (twists over
``/ws/control``, a drag target for kinesthetic mode), trains EnBIP on joint angles only (kinesthetic
F/T holds the teacher's hand force, so it is left out), runs the policy with a push (backwards
along the approach by default) and optionally an obstruction, and prints the phase trace around
each disturbance and the outcome.

    python examples/teach_in_app.py [--data DIR] [--push-n 20 --push-s 1.5 --push-at 3]
        [--obstruct-phase 0.7 --obstruct-s 4] [--baseline] [--trace-out trace.csv]
        [--skip-teach | --retrain | --model ID]
"""

from __future__ import annotations

import argparse
import csv
import json
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from fastapi.testclient import TestClient

from server.app import create_app
from server.seat_gate import SEAT_HEADER
from server.settings import ServerSettings
from server.state import AppState, current_state
from sim.vocabulary import PUSH_DIRECTIONS, PUSH_TARGETS

if TYPE_CHECKING:
    from fastapi import FastAPI

    from sim.bracket import BracketLayout
    from sim.world import World

TWIST_HZ = 50.0
"""Rate at which the 'user' sends twists / drag targets [Hz]."""
RESUME_RISE = 0.02
"""The phase has resumed once it exceeds its largest value during the disturbance by this [-]."""


@dataclass(frozen=True)
class Sample:
    """One telemetry frame of the run (times from the run start, sim time)."""

    t: float  # [s]
    phase: float
    var: float
    pushing: bool
    obstruction: bool
    bracket: np.ndarray  # (7,)
    tcp: np.ndarray  # (n_arms, 7)


def _waypoints(world: World) -> list[np.ndarray]:
    """Bracket targets a person aims for: above the pegs, then seated (world frame) [m]."""
    L = world.scene.layout
    above = np.array([*L.fixture_xy, L.peg_tip_z_m + 0.03])
    seat = np.array([*L.fixture_xy, L.seated_z_m - 0.004])
    return [above, seat]


def _state(client: TestClient) -> AppState:
    """The shared state of the app ``client`` runs (``create_app``'s, its lifespan started)."""
    state = current_state(cast("FastAPI", client.app))
    if state is None:
        raise RuntimeError("the app's lifespan has not started: no AppState yet")
    return state


def _rot(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion wxyz."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def record(
    client: TestClient, mode: str, seed: int, *, seconds: float = 14.0, pause_s: float = 0.0
) -> int:
    """Record one demonstration in ``mode`` ("space_mouse" or "kinesthetic"); returns its id.

    Once aligned above the pegs (within 2 mm) the 'user' lets go of the input for ``pause_s``
    [s] of sim time, as people stop and look before they descend."""
    session = _state(client).session
    client.post("/api/reset", json={"seed": seed})
    with client.websocket_connect("/ws/control") as ws:
        hello = json.loads(ws.receive_text())
        seat = {SEAT_HEADER: hello["view_key"]}  # REST from the driver carries its seat key
        ws.send_text(json.dumps({"type": "claim"}))
        ws.send_text(json.dumps({"type": "mode", "mode": mode}))
        time.sleep(0.2)
        targets = _waypoints(session.world)
        started = client.post("/api/recording/start", json={"operator": "P01"}, headers=seat)
        assert started.status_code == 200, started.text
        k, t_end = 0, session.latest().t + seconds + pause_s  # sim time: holds on a busy machine
        wall_end = time.monotonic() + 4.0 * (seconds + pause_s)
        pause_until = None
        while time.monotonic() < wall_end:
            frame = session.latest()
            if frame.t >= t_end:
                break
            p, q = np.asarray(frame.bracket[:3]), np.asarray(frame.bracket[3:])
            err = targets[k] - p
            lateral = float(np.linalg.norm(err[:2]))
            if k == 0 and lateral < 0.002 and abs(err[2]) < 0.008:
                if pause_until is None:
                    pause_until = frame.t + pause_s  # stop and look (sim time)
                    hold = [*p.tolist(), 1.0, 0.0, 0.0, 0.0]
                if frame.t >= pause_until:
                    k = 1  # aligned above the pegs: go down
                elif mode == "space_mouse":
                    ws.send_text(json.dumps({"type": "twist", "v": [0.0] * 6}))
                    time.sleep(1.0 / TWIST_HZ)
                    continue
                else:  # keep holding the bracket where it is
                    ws.send_text(json.dumps({"type": "drag", "pose": hold}))
                    time.sleep(1.0 / TWIST_HZ)
                    continue
            if k == 1 and lateral > 0.002:
                err[2] = 0.0  # re-align before pushing down, as a person would
            if mode == "space_mouse":
                v_w = np.clip(1.5 * err, -0.05, 0.05)
                v_b = _rot(q).T @ v_w
                ws.send_text(json.dumps({"type": "twist", "v": [*v_b.tolist(), 0, 0, 0]}))
            else:  # hold the bracket level while pulling it along
                step = np.clip(err, -0.06, 0.06)
                pose = [*(p + step).tolist(), 1.0, 0.0, 0.0, 0.0]
                ws.send_text(json.dumps({"type": "drag", "pose": pose}))
            time.sleep(1.0 / TWIST_HZ)
            if k == 1 and frame.inserted:
                break
        if mode == "kinesthetic":
            ws.send_text(json.dumps({"type": "drag", "pose": None}))
        r = client.post("/api/recording/stop", headers=seat)
        ws.send_text(json.dumps({"type": "mode", "mode": "idle"}))
    r.raise_for_status()
    demo = r.json()
    print(f"  {mode:12s} demo {demo['id']}: {demo['n_samples']} samples, inserted={frame.inserted}")
    return int(demo["id"])


def teach(client: TestClient, n_sm: int, n_k: int, pause_s: float = 0.0) -> int | None:
    """Record the demos and train EnBIP on joints; returns the model id (None if it failed)."""
    print(f"recording {n_sm} space-mouse + {n_k} kinesthetic demonstrations (real time)...")
    ids = [record(client, "space_mouse", 1 + i, pause_s=pause_s) for i in range(n_sm)]
    ids += [
        record(client, "kinesthetic", 1 + n_sm + i, seconds=20.0, pause_s=pause_s)
        for i in range(n_k)
    ]
    return train(client, ids)


def train(client: TestClient, ids: list[int]) -> int | None:
    """Train EnBIP on joints from demos ``ids``; returns the model id (None if it failed)."""
    job = client.post(
        "/api/models", json={"kind": "enbip", "demo_ids": ids, "observe": ["joints"]}
    ).json()
    while (status := client.get(f"/api/jobs/{job['job_id']}").json())["status"] not in (
        "done",
        "failed",
    ):
        time.sleep(0.2)
    if status["status"] != "done":
        print(f"training failed: {status.get('error')}")
        return None
    return int(status["model_id"])


def run(
    client: TestClient, model_id: int, args: argparse.Namespace
) -> tuple[list[Sample], dict[str, Any]]:
    """Run the policy with the disturbances of ``args``; returns the trace and the run record."""
    session = _state(client).session
    client.post("/api/reset", json={"seed": args.seed})
    rec = client.post("/api/runs", json={"model_id": model_id}).json()
    t0 = session.latest().t
    trace: list[Sample] = []
    pushed = obstructed = obstruction_done = False
    t_on = None if args.obstruct_phase <= 1.0 else args.obstruct_at  # obstruction start [s]
    seq = -1
    deadline = time.monotonic() + 160.0  # the run times out by itself (sim time)
    while time.monotonic() < deadline:
        f = session.latest()
        t = f.t - t0
        if f.seq != seq and f.phase_mean is not None:
            seq = f.seq
            trace.append(
                Sample(
                    t, f.phase_mean, f.phase_var or 0.0, f.pushing, f.obstruction, f.bracket, f.tcp
                )
            )
        if args.push_n > 0 and not pushed and t >= args.push_at:
            body = {"target": args.push_target, "force_n": args.push_n}
            body |= {"duration_s": args.push_s, "direction": args.push_dir}
            client.post("/api/disturbance/push", json=body).raise_for_status()
            pushed = True
        if t_on is None and f.phase_mean is not None and f.phase_mean >= args.obstruct_phase:
            t_on = t  # like a person watching the phase plot
        if args.obstruct_s > 0 and not obstruction_done and t_on is not None:
            want = t_on <= t < t_on + args.obstruct_s
            if want != obstructed:
                client.post("/api/disturbance/obstruction", json={"enabled": want})
                obstructed = want
                obstruction_done = not want
        runs = client.get("/api/runs").json()
        if runs and runs[-1]["id"] == rec["id"] and runs[-1]["stopped"] is not None:
            break
        time.sleep(0.02)
    if obstructed:
        client.post("/api/disturbance/obstruction", json={"enabled": False})
    return trace, client.get("/api/runs").json()[-1]


def windows(trace: list[Sample], flag: str) -> list[tuple[int, int]]:
    """Index ranges [i0, i1) of the trace where ``flag`` ("pushing"/"obstruction") is set."""
    on = np.array([getattr(s, flag) for s in trace], dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate(([False], on, [False])).astype(int)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def _interp_xyz(t: np.ndarray, tb: np.ndarray, rows: list[np.ndarray]) -> np.ndarray:
    """Positions (len(t), 3) [m] of ``rows`` (poses sampled at ``tb``) interpolated at ``t``."""
    xyz = np.array([r[:3] for r in rows])
    return np.stack([np.interp(t, tb, xyz[:, j]) for j in range(3)], axis=1)


def report(
    trace: list[Sample],
    name: str,
    window: tuple[int, int],
    layout: BracketLayout,
    backwards: np.ndarray,
    base: list[Sample] | None,
) -> None:
    """Print phase (and displacement) figures for the disturbance in trace[i0:i1]; with ``base``
    (an undisturbed run of the same seed) also how far the phase fell behind it."""
    i0, i1 = window
    t = np.array([s.t for s in trace])
    ph = np.array([s.phase for s in trace])
    during = ph[i0:i1]
    rise = float(during.max() - ph[i0])
    after = np.flatnonzero((t > t[i1 - 1]) & (ph > during.max() + RESUME_RISE))
    resume = f"{t[after[0]] - t[i1 - 1]:.2f} s" if after.size else "never (run ended)"
    span = t[i1 - 1] - t[i0]
    print(
        f"{name} {t[i0]:.2f}–{t[i1 - 1]:.2f} s: phase at start {ph[i0]:.3f}, during min "
        f"{during.min():.3f} max {during.max():.3f} (rise {rise:+.3f} in {span:.2f} s), "
        f"at end {ph[i1 - 1]:.3f}; resumed (> max + {RESUME_RISE}) {resume} after the end"
    )
    b = np.array([s.bracket[:3] for s in trace])
    tcp = np.array([s.tcp[0, :3] for s in trace])
    ref_b, ref_tcp = b[i0], tcp[i0]  # without a baseline: displacement from the start
    if base is not None:
        tb = np.array([s.t for s in base])
        pb = np.interp(t, tb, [s.phase for s in base])
        high = np.flatnonzero(np.array([s.phase for s in base]) >= 0.97)
        t_release = tb[high[0]] if high.size else tb[-1]  # compare while the baseline runs
        live = t[i0:] <= t_release
        lag = np.where(live, pb[i0:] - ph[i0:], -np.inf)
        k = int(np.argmax(lag))
        print(
            f"  undisturbed run: phase {pb[i0]:.3f} at the start, {pb[i1 - 1]:.3f} at the end; "
            f"behind it by {pb[i1 - 1] - ph[i1 - 1]:+.3f} at the end, at most {lag[k]:+.3f} "
            f"(t = {t[i0 + k]:.2f} s)"
        )
        ref_b = _interp_xyz(t[i0:i1], tb, [s.bracket for s in base])
        ref_tcp = _interp_xyz(t[i0:i1], tb, [s.tcp[0] for s in base])
    if name == "push":
        u = np.array([*backwards, 0.0])
        back_b = float(((b[i0:i1] - ref_b) @ u).max())
        back_t = float(((tcp[i0:i1] - ref_tcp) @ u).max())
        what = "the undisturbed run" if base is not None else "where the push started"
        print(
            f"  pushed backwards of {what}: bracket {back_b * 1e3:.1f} mm, "
            f"UR5 TCP {back_t * 1e3:.1f} mm (peak)"
        )
    else:
        from sim.bracket import PLATE_THICKNESS_M

        gap = b[i0:i1, 2] - PLATE_THICKNESS_M / 2 - layout.peg_tip_z_m
        print(
            f"  plate bottom above the peg tips during it: min {gap.min() * 1e3:.1f} mm, "
            f"at its end {gap[-1] * 1e3:.1f} mm"
        )


def print_trace(trace: list[Sample], marks: list[tuple[int, int]]) -> None:
    """The phase every ~0.5 s, denser (every ~0.1 s) from 1 s before to 2 s after a disturbance."""
    t = np.array([s.t for s in trace])
    near = np.zeros(len(trace), dtype=bool)
    for i0, i1 in marks:
        near |= (t >= t[i0] - 1.0) & (t <= t[i1 - 1] + 2.0)
    last = -1e9
    for s, close in zip(trace, near, strict=True):
        if s.t - last >= (0.1 if close else 0.5):
            last = s.t
            tag = ("P" if s.pushing else " ") + ("O" if s.obstruction else " ")
            print(f"  t={s.t:5.2f} s {tag} phase={s.phase:.3f} ± {2 * np.sqrt(s.var):.3f}")


def save_trace(path: Path, trace: list[Sample]) -> None:
    """CSV: t [s], phase mean, phase var, pushing, obstruction, bracket xyz [m], UR5 TCP xyz [m]."""
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        cols = ["t", "phase_mean", "phase_var", "pushing", "obstruction"]
        w.writerow([*cols, "bracket_x", "bracket_y", "bracket_z", "tcp0_x", "tcp0_y", "tcp0_z"])
        for s in trace:
            w.writerow(
                [
                    f"{s.t:.4f}",
                    f"{s.phase:.5f}",
                    f"{s.var:.3g}",
                    int(s.pushing),
                    int(s.obstruction),
                    *(f"{x:.5f}" for x in s.bracket[:3]),
                    *(f"{x:.5f}" for x in s.tcp[0, :3]),
                ]
            )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--data", type=Path, default=None, help="data folder (default: a temp dir)")
    ap.add_argument("--skip-teach", action="store_true", help="reuse the newest model in --data")
    ap.add_argument("--retrain", action="store_true", help="train anew on the demos in --data")
    ap.add_argument("--model", type=int, default=None, help="run this model id of --data")
    ap.add_argument("--space-mouse", type=int, default=3, help="space-mouse demos to record")
    ap.add_argument("--kinesthetic", type=int, default=3, help="kinesthetic demos to record")
    ap.add_argument("--seed", type=int, default=7, help="scene seed of the policy run")
    ap.add_argument("--pause", type=float, default=0.0, help="stop and look above the pegs [s]")
    ap.add_argument(
        "--push-n", type=float, default=20.0, help="push force [N] (0: no push); the page's default"
    )
    ap.add_argument("--push-s", type=float, default=1.5, help="push duration [s]")
    ap.add_argument("--push-at", type=float, default=3.0, help="push start after the run start [s]")
    ap.add_argument("--push-dir", choices=PUSH_DIRECTIONS, default="backwards")
    ap.add_argument("--push-target", choices=PUSH_TARGETS, default="ur5_gripper")
    ap.add_argument("--obstruct-at", type=float, default=8.0, help="obstruction on [s] of the run")
    ap.add_argument(
        "--obstruct-phase",
        type=float,
        default=2.0,
        help="instead, obstruction on once the phase reaches this (≤ 1; 0.7: before the descent)",
    )
    ap.add_argument(
        "--obstruct-s", type=float, default=0.0, help="obstruction length [s] (0: none)"
    )
    ap.add_argument("--trace-out", type=Path, default=None, help="write the phase trace as CSV")
    ap.add_argument(
        "--baseline", action="store_true", help="run undisturbed first and compare the phase"
    )
    args = ap.parse_args()
    data = args.data or Path(tempfile.mkdtemp(prefix="bimanual-teach-"))
    settings = ServerSettings(data_dir=data, scene="bimanual", ui=False, spacemouse="off")
    with TestClient(create_app(settings)) as client:
        if args.retrain:
            ids = [int(d["id"]) for d in client.get("/api/demos").json()]
            print(f"training EnBIP on the {len(ids)} demos in {data}...")
            if not ids or (model_id := train(client, ids)) is None:
                return 1
        elif args.skip_teach or args.model is not None:
            models = [int(m["id"]) for m in client.get("/api/models").json()]
            if not models or (args.model is not None and args.model not in models):
                print(f"no model {args.model or ''} in {data}; run without --skip-teach first")
                return 1
            model_id = models[-1] if args.model is None else args.model
        elif (model_id := teach(client, args.space_mouse, args.kinesthetic, args.pause)) is None:
            return 1
        base = None
        if args.baseline:
            print(f"undisturbed run of model {model_id} (seed {args.seed})...")
            quiet = argparse.Namespace(**{**vars(args), "push_n": 0.0, "obstruct_s": 0.0})
            base, base_final = run(client, model_id, quiet)
            print(f"  outcome: {base_final.get('outcome')}")
        print(f"running model {model_id} (seed {args.seed}) with the disturbances...")
        trace, final = run(client, model_id, args)
        world = _state(client).session.world
        layout = world.scene.layout
    if args.trace_out is not None:
        save_trace(args.trace_out, trace)
    from sim.disturbance import backwards_xy

    marks = [("push", w) for w in windows(trace, "pushing")]
    marks += [("obstruction", w) for w in windows(trace, "obstruction")]
    print_trace(trace, [w for _, w in marks])
    for name, w in marks:
        report(trace, name, w, layout, backwards_xy(layout, trace[w[0]].bracket[:2]), base)
    print(f"outcome: {final.get('outcome')} success={final.get('success')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
