"""A small synthetic results folder with known closed-form answers, for the report tests.

Two trials in a tilted motion plane (x axis 30 deg from lab x):

``strike01``
    Handle: a minimum-jerk strike (0, 0) -> (0.3, 0.1) m over 1 s from t0 = 0.5 s, so the peak
    handle speed is 1.875 * |D| / t_f at t = 1.0 s. The 5-link whip (0.05 m links) stays straight
    and swings by phi(t). A ``target`` marker sits 4 mm beside the tip's position at t = 2.0 s.
    SIM.csv: the analytic tip shifted by exactly +2 cm in x, and thrown 1 m off while the
    recorded tip is missing (frames 120-129), which must not count. ROBOT.csv: minimum-jerk
    joint motions whose peak joint-4 velocity is exactly a quarter of its limit.
``prep01``
    Handle: preparing and striking; the target comes from session.json; no robot export; the
    identification block of whip.json holds its tip error (3.1 cm, a FAIL of nothing: passes).

Hit map: 5 x 4 targets, striking hits x <= 0.5 m, preparing and striking x <= 0.6 m;
``J_effort_dynamic`` = (5 + x) for striking only and (4 + x) for preparing and striking (N²).

ROBOT.csv's torques: ``tau_i(t) = TAU_PEAK_i sin(pi t / ROBOT_T)`` (N·m), so joint 5 uses
exactly half of its 12 N·m at t = 2 s. The executed record of strike01
(``robot/strike01.executed.parquet``): the commanded path one cycle late plus 1 mrad on joint 2.
session.json says the capture ``cap`` was split into ``strike01`` and ``prep01`` (windows
0.0-3.0 s each, as both trials span 0-3 s).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from mocapwhip._io import write_json
from mocapwhip.ingest.trial import PlaneMapping, Trial, write_trial
from mocapwhip.minjerk import path_from_params, shape

FS = 100.0
N_FRAMES = 301
N_LINKS = 5
LINK = 0.05
ANGLE = np.deg2rad(30.0)
PLANE = PlaneMapping(origin=np.array([1.0, 2.0, 0.5]),
                     x_axis=np.array([np.cos(ANGLE), np.sin(ANGLE), 0.0]),
                     z_axis=np.array([0.0, 0.0, 1.0]))
STRIKE = {"x_i": 0.0, "z_i": 0.0, "x_f": 0.3, "z_f": 0.1, "t_f": 1.0}
PREP = {"x1_i": 0.0, "z1_i": 0.0, "x1_f": -0.1, "z1_f": 0.05, "t1_f": 0.8, "x2_f": 0.25,
        "z2_f": 0.05, "t2_f": 0.9, "overlap": 30.0}
T0 = 0.5
TIP_GAP = slice(120, 130)
SIM_OFFSET_X = 0.02
TARGET_OFFSET = np.array([0.0, 0.004])
PREP_TARGET = (0.35, -0.1)
PREP_TIP_ERROR = 0.031
ROBOT_T = 4.0
ROBOT_MOVE = (1.0, 3.0)  # s: start, duration of the joint-space minimum-jerk motion
#: joint amplitudes (rad); joint 4's peak velocity is a quarter of its 2.62 rad/s limit
ROBOT_A = np.array([0.2, 0.3, 0.0, 0.25 * 2.62 * ROBOT_MOVE[1] / 1.875, 0.0, 0.4, 0.1])
ROBOT_HOME = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
TAU_PEAK = np.array([40.0, 60.0, 10.0, 30.0, 6.0, 3.0, 1.0])
EXEC_OFFSET_RAD = 0.001
ALL_PARTS = ("ingest", "fits", "whip", "sims", "robot", "hitmap", "session", "executed")


def phi(t: np.ndarray) -> np.ndarray:
    """Whip angle from straight down (rad): a smooth swing."""
    return 0.9 * np.sin(np.pi * np.clip((t - 0.5) / 2.0, 0.0, 1.0)) ** 2


def dphi(t: np.ndarray) -> np.ndarray:
    u = np.clip((t - 0.5) / 2.0, 0.0, 1.0)
    inside = ((t - 0.5) / 2.0 >= 0) & ((t - 0.5) / 2.0 <= 1)
    return np.where(inside, 0.9 * 2 * np.sin(np.pi * u) * np.cos(np.pi * u) * np.pi / 2.0, 0.0)


@dataclass(frozen=True)
class TrialTruth:
    name: str
    strategy: str
    params: dict
    time: np.ndarray
    handle: np.ndarray      # (n, 2) plane
    handle_v: np.ndarray
    tip: np.ndarray         # (n, 2) plane
    tip_v: np.ndarray
    target: tuple[float, float]


def _to_lab(xz: np.ndarray) -> np.ndarray:
    return PLANE.origin + xz[..., :1] * PLANE.x_axis + xz[..., 1:2] * PLANE.z_axis


def _vec_to_lab(v: np.ndarray) -> np.ndarray:
    return v[..., :1] * PLANE.x_axis + v[..., 1:2] * PLANE.z_axis


def tip_of(handle: np.ndarray, t: np.ndarray) -> np.ndarray:
    p = phi(t)
    return handle + N_LINKS * LINK * np.stack([np.sin(p), -np.cos(p)], axis=-1)


def make_trial(name: str, strategy: str, params: dict, rng: np.random.Generator, *,
               with_target_marker: bool) -> tuple[Trial, TrialTruth]:
    t = np.arange(N_FRAMES) / FS
    path = path_from_params(strategy, params, t0=T0)
    h, hv, ha = path.position(t), path.velocity(t), path.acceleration(t)
    p, dp = phi(t), dphi(t)
    direction = np.stack([np.sin(p), -np.cos(p)], axis=-1)
    ddir = np.stack([np.cos(p), np.sin(p)], axis=-1) * dp[:, None]
    names = ["Shoulder", "Handle"] + [f"W{k:02d}" for k in range(1, N_LINKS + 1)]
    roles = {"shoulder": "Shoulder", "handle": "Handle"}
    roles.update({f"link_{k}": f"W{k:02d}" for k in range(1, N_LINKS + 1)})
    plane_pos = [np.tile([-0.3, 0.5], (N_FRAMES, 1)), h]
    plane_vel = [np.zeros((N_FRAMES, 2)), hv]
    for k in range(1, N_LINKS + 1):
        plane_pos.append(h + k * LINK * direction)
        plane_vel.append(hv + k * LINK * ddir)
    tip = plane_pos[-1]
    target = tuple((tip[200] + TARGET_OFFSET).tolist())
    if with_target_marker:
        names.append("Target")
        roles["target"] = "Target"
        plane_pos.append(np.tile(target, (N_FRAMES, 1)))
        plane_vel.append(np.zeros((N_FRAMES, 2)))
    pos = _to_lab(np.stack(plane_pos, axis=1))
    vel = _vec_to_lab(np.stack(plane_vel, axis=1))
    acc = np.zeros_like(vel)
    acc[:, 1] = _vec_to_lab(ha)
    raw = pos + rng.normal(0.0, 0.001, pos.shape)
    filled = np.zeros(pos.shape[:2], bool)
    tip_j = names.index(f"W{N_LINKS:02d}")
    raw[TIP_GAP, tip_j] = np.nan
    filled[TIP_GAP, tip_j] = True
    l3 = names.index("W03")
    raw[200:241, l3] = np.nan
    filled[200:241, l3] = True
    pos[200:241, l3] = np.nan  # too long to fill: left missing
    vel[200:241, l3] = np.nan
    trial = Trial(name=name, frame=np.arange(1, N_FRAMES + 1), time=t, markers=tuple(names),
                  positions=pos, velocities=vel, accelerations=acc, raw=raw, filled=filled,
                  roles=roles, plane=PLANE, metadata={"qtm": {"frequency": FS}})
    truth = TrialTruth(name, strategy, dict(params), t, h, hv, tip,
                       hv + N_LINKS * LINK * ddir, target)
    return trial, truth


def fit_json(strategy: str, rmse: float, r2: float) -> dict:
    other = "prepare_strike" if strategy == "strike" else "strike"
    fake_other = ({"x_i": 0.01, "z_i": 0.0, "x_f": 0.28, "z_f": 0.09, "t_f": 1.1}
                  if other == "strike" else
                  {"x1_i": 0.0, "z1_i": 0.0, "x1_f": -0.005, "z1_f": 0.0, "t1_f": 0.3,
                   "x2_f": 0.3, "z2_f": 0.1, "t2_f": 1.0, "overlap": 90.0})
    true = STRIKE if strategy == "strike" else PREP
    return {"model": strategy, "t0": T0,
            strategy: {"params": true, "stderr": {k: 1e-4 for k in true}, "rmse_m": rmse,
                       "r2": r2, "bic": -1234.5},
            other: {"params": fake_other, "stderr": {k: 2e-3 for k in fake_other},
                    "rmse_m": 3 * rmse, "r2": r2 - 0.01, "bic": -1100.25},
            "plane": PLANE.to_dict()}


def sim_frame(truth: TrialTruth) -> pd.DataFrame:
    t = np.round(np.arange(0, 1501) * 0.002, 12)
    path = path_from_params(truth.strategy, truth.params, t0=T0)
    h = path.position(t)
    tip = tip_of(h, t)
    tip[:, 0] += SIM_OFFSET_X
    off = (t > 1.191) & (t < 1.299)  # the recorded tip is missing here: must not count
    tip[off, 0] += 1.0
    q = np.zeros((t.size, N_LINKS))
    q[:, 0] = phi(t)
    return pd.DataFrame({"t": t, "handle_x": h[:, 0], "handle_z": h[:, 1], "tip_x": tip[:, 0],
                         "tip_z": tip[:, 1], "lambda_x": 0.1 * np.sin(t),
                         "lambda_z": 0.49 + 0.2 * np.cos(t),
                         **{f"q{i + 1}": q[:, i] for i in range(N_LINKS)}})


def robot_frame() -> pd.DataFrame:
    t = np.arange(int(ROBOT_T * 1000) + 1) / 1000.0
    start, dur = ROBOT_MOVE
    tau = (t - start) / dur
    q = ROBOT_HOME + np.outer(shape(tau, 0), ROBOT_A)
    dq = np.outer(shape(tau, 1) / dur, ROBOT_A)
    tau = np.outer(np.sin(np.pi * t / ROBOT_T), TAU_PEAK)
    return pd.DataFrame({"t": t, **{f"q{i + 1}": q[:, i] for i in range(7)},
                         **{f"dq{i + 1}": dq[:, i] for i in range(7)},
                         **{f"tau{i + 1}": tau[:, i] for i in range(7)}})


def torque_block() -> dict:
    """ROBOT.json's ``torque`` block for :func:`robot_frame`."""
    return {"peak_abs_tau_nm": TAU_PEAK.tolist(), "peak_abs_dtau_nm_s": [40.0] * 7,
            "tau_max_nm": [87.0] * 4 + [12.0] * 3, "dtau_max_nm_s": [1000.0] * 7,
            "utilisation": {"joint torque": (TAU_PEAK / np.array([87.0] * 4 + [12.0] * 3)).tolist(),
                            "joint torque rate": [0.04] * 7},
            "load": {"tool_mass_kg": 0.35, "tool_offset_m": 0.1,
                     "whip": {"source": "whip.json", "params": {}, "mass_kg": 0.05},
                     "whip_force_included": True, "whip_force": "simulated",
                     "payload_kg": 0.4, "payload_max_kg": 3.0, "note": ""}}


def executed_record():
    """strike01 played: the command one cycle late, joint 2 off by 1 mrad, 20 approach cycles."""
    from mocapwhip.robot.executed import ExecutedRecord

    r = robot_frame()
    q = r[[f"q{i + 1}" for i in range(7)]].to_numpy()
    dq = r[[f"dq{i + 1}" for i in range(7)]].to_numpy()
    n = q.shape[0]
    t = (np.arange(-20, n)) / 1000.0
    k = np.clip(np.arange(-20, n) - 1, 0, n - 1)
    qe = q[k].copy()
    qe[:, 1] += EXEC_OFFSET_RAD
    meta = {"robot_csv": "robot/strike01.csv", "host": "sim", "completed": True, "errors": [],
            "n_cycles": int(t.size), "skipped_cycles": 0,
            "whip": {"target": [0.5, -0.6], "min_tip_distance_m": 0.0061, "target_hit": True,
                     "hit_distance_m": 0.01, "predicted_min_tip_distance_m": 0.0052,
                     "notes": []}}
    return ExecutedRecord(t, qe, q[k], dq[k], np.zeros_like(qe), meta=meta)


def hitmap_frame() -> pd.DataFrame:
    rows = []
    for x in np.round(np.arange(0.3, 0.71, 0.1), 3):
        for z in np.round(np.arange(-0.9, -0.59, 0.1), 3):
            for s, reach in (("strike", 0.5), ("prepare_strike", 0.6)):
                hit = bool(x <= reach + 1e-9)
                eff = (20.0 if s == "strike" else 15.0) + 10 * x - 5 * z
                rows.append({"target_x": x, "target_z": z, "strategy": s, "hit": hit,
                             "min_distance_m": 0.004 if hit else 0.05 + x - reach,
                             "t_hit_s": 1.2, "J": eff, "J_error": 0.0 if hit else 0.01,
                             "J_effort": eff, "lambda_rms_N": np.sqrt(eff / 2000.0),
                             "evaluations": 50, "wall_s": 0.1, "method": "default",
                             "converged": True, "t_end_s": 3.0, "p_t_f": 1.5,
                             "J_effort_dynamic": (5.0 if s == "strike" else 4.0) + x})
    return pd.DataFrame(rows)


def build_results(root: Path, rng: np.random.Generator, parts: Iterable[str] = ALL_PARTS
                  ) -> dict[str, TrialTruth]:
    """Write the synthetic results folder under ``root``; return the truth per trial."""
    parts = set(parts)
    tr1, t1 = make_trial("strike01", "strike", STRIKE, rng, with_target_marker=True)
    tr2, t2 = make_trial("prep01", "prepare_strike", PREP, rng, with_target_marker=False)
    t2 = TrialTruth(**{**t2.__dict__, "target": PREP_TARGET})
    if "ingest" in parts:
        write_trial(tr1, root / "ingest")
        write_trial(tr2, root / "ingest")
    if "fits" in parts:
        write_json(root / "fits" / "strike01.json", fit_json("strike", 0.00123, 0.99871))
        write_json(root / "fits" / "prep01.json", fit_json("prepare_strike", 0.00234, 0.99562))
    if "whip" in parts:
        write_json(root / "whip.json", {
            "n_links": N_LINKS, "link_length": LINK, "link_mass": 0.01, "stiffness": 0.0523,
            "damping": 0.00481, "gravity": 9.81,
            "identification": {"tip_error_mean_m": 0.0256, "tip_error_rms_m": 0.0281,
                               "passes_5cm": True, "stderr": {"stiffness": 0.0012,
                                                              "damping": 0.00011},
                               "trials": [{"trial": "prep01", "tip_error_mean_m": PREP_TIP_ERROR,
                                           "tip_error_rms_m": 0.035, "tip_error_max_m": 0.071,
                                           "passes_5cm": True}]}})
    if "sims" in parts:
        for truth in (t1, t2):
            (root / "sims").mkdir(parents=True, exist_ok=True)
            sim_frame(truth).to_csv(root / "sims" / f"{truth.name}.csv", index=False)
    if "robot" in parts:
        (root / "robot").mkdir(parents=True, exist_ok=True)
        robot_frame().to_csv(root / "robot" / "strike01.csv", index=False)
        write_json(root / "robot" / "strike01.json", {
            "anchor": [0.3, 0.0, 0.7], "scale": 1.0, "tool_offset_m": 0.1,
            "home_q": ROBOT_HOME.tolist(), "strategy_start_s": ROBOT_MOVE[0], "time_scale": 1.0,
            "utilisation": {"joint position": [0.1, 0.2, 0.0, 0.61, 0.0, 0.3, 0.2],
                            "joint velocity": [0.2, 0.3, 0.0, 0.5, 0.0, 0.25, 0.05],
                            "joint acceleration": [0.1, 0.1, 0.0, 0.73, 0.0, 0.1, 0.02],
                            "joint jerk": [0.01, 0.01, 0.0, 0.02, 0.0, 0.01, 0.0],
                            "cartesian translation velocity": [0.42]},
            "limits_passed": True, "exported_with_violations": False,
            "torque": torque_block()})
    if "executed" in parts and "robot" in parts:
        from mocapwhip.robot.executed import write_executed

        write_executed(root / "robot" / "strike01.executed.parquet", executed_record())
    if "hitmap" in parts:
        (root / "hitmap").mkdir(parents=True, exist_ok=True)
        hitmap_frame().to_parquet(root / "hitmap" / "hitmap.parquet", index=False)
    if "session" in parts:
        write_json(root / "session.json", {"name": "synthetic session",
                                           "trials": [{"trial": "prep01",
                                                       "target": list(PREP_TARGET)}],
                                           "split": "auto",
                                           "captures": [{"name": "cap", "source": "cap.tsv",
                                                         "windows_s": [[0.0, 3.0], [0.0, 3.0]],
                                                         "trials": ["strike01", "prep01"]}]})
    return {"strike01": t1, "prep01": t2}


# -- reading a PDF back without extra dependencies --------------------------------------------
def _literal_strings(op: bytes) -> list[bytes]:
    """The literal (...) strings of a PDF text-showing operand, unescaped."""
    out, i, n = [], 0, len(op)
    while i < n:
        if op[i:i + 1] != b"(":
            i += 1
            continue
        depth, i, buf = 1, i + 1, bytearray()
        while i < n and depth:
            c = op[i:i + 1]
            if c == b"\\":
                nxt = op[i + 1:i + 2]
                if nxt.isdigit():
                    j = i + 1
                    while j < min(i + 4, n) and op[j:j + 1].isdigit():
                        j += 1
                    buf.append(int(op[i + 1:j], 8) & 0xFF)
                    i = j
                    continue
                buf += {b"n": b"\n", b"r": b"\r", b"t": b"\t", b"b": b"\b", b"f": b"\f"}.get(nxt, nxt)
                i += 2
                continue
            if c == b"(":
                depth += 1
            elif c == b")":
                depth -= 1
                if depth == 0:
                    i += 1
                    break
            buf += c
            i += 1
        out.append(bytes(buf))
    return out


def pdf_pages_text(path: Path) -> list[list[str]]:
    """Per page, the strings of its text objects (BT ... ET), decoded (UTF-16BE or Latin-1).

    Works for matplotlib's PDF output (Flate streams, Type 42 fonts): enough to check that the
    report's numbers are real text.
    """
    import re
    import unicodedata
    import zlib

    data = path.read_bytes()
    pages = []
    for m in re.finditer(rb"/Type\s*/Page\b(.*?)>>", data, re.S):
        ref = re.search(rb"/Contents\s+(\d+)\s+0\s+R", m.group(1))
        if ref is None:
            pages.append([])
            continue
        obj = re.search(rb"(?:^|\s)" + ref.group(1) + rb"\s+0\s+obj(.*?)endobj", data, re.S)
        body = obj.group(1) if obj else b""
        sm = re.search(rb"stream\r?\n(.*)\r?\nendstream", body, re.S)
        raw = sm.group(1) if sm else b""
        try:
            content = zlib.decompress(raw)
        except zlib.error:
            content = raw
        texts = []
        for bt in re.findall(rb"BT(.*?)ET", content, re.S):
            parts = []
            for op in re.findall(rb"(\[.*?\]\s*TJ|\(.*?\)\s*Tj)", bt, re.S):
                for s in _literal_strings(op):
                    high = s[0::2]
                    if len(s) % 2 == 0 and high and high.count(0) >= len(high) / 2:
                        parts.append(s.decode("utf-16-be", errors="replace"))
                    else:
                        parts.append(s.decode("latin-1"))
            if parts:  # NFKC folds ligature glyphs (U+FB01 "fi") back into letters
                texts.append(unicodedata.normalize("NFKC", "".join(parts)))
        pages.append(texts)
    return pages
