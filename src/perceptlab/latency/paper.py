"""The speed claims of papers 000, 001 and 002, and the fast path's targets, checked on
this machine's measurements (notebook 05).

Each claim function returns ``{"claim", "reproduced": True | False | None, "evidence",
"margin"}``; None means "not testable on this run" and the evidence says why. Only the
*shape* of a claim is ever checked (who meets 5 Hz, which ratio is near 1), never a
millisecond figure from other hardware. :func:`results_table` builds the notebook's final
table (paper's number, ours, what is comparable).
"""

from __future__ import annotations

# the papers' printed numbers that notebook 05 compares with
PAPER = {
    "000_fig5_realtime_hz": 5,
    "000_fig5_batch": 20,
    "000_proposals_ms": 4,
    "001_table4_params_reduction_pct": 39,
    "001_table4_time_reduction_pct": 35,
    "001_table4_xavier_time_reduction_pct": 37.8,
    "002_end_to_end_fps_1_to_9": [45, 35],
    "002_pose_fps_1_to_9": [60, 40],
    "002_optimised_fps_gain_pct": 73,
}
REALTIME_NETS = ("donet", "mobilenet_v2_0.25")  # the two that meet 5 Hz in paper 000 V-B
ABOUT_SAME = 0.15  # "about the same" latency: within 15 %
# the fast path's targets at batch 20 (Hz) on two threads
FAST_TARGETS_HZ = {"donet": 60.0, "mobilenet_v2_0.25": 10.0}


def realtime_claim(person_nets: dict, full_size: bool) -> dict:
    """Paper 000 V-B: DONet and MobileNetV2 0.25 meet 5 Hz on the CPU at batch 20.

    ``person_nets[name]["hz_best_cpu"]`` is the best CPU setting's rate; ``full_size``
    says whether the paper's input sizes and batch were used (otherwise not testable).
    The margin is the slower of the two nets' rate over 5 Hz, minus one.
    """
    claim = "DONet and MobileNetV2 0.25 meet 5 Hz on the CPU with a batch of 20 (paper 000 V-B)"
    hz = {n: e["hz_best_cpu"] for n, e in person_nets.items()}
    fast = sorted(n for n, v in hz.items() if v >= PAPER["000_fig5_realtime_hz"])
    evidence = "Hz, best CPU setting: " + ", ".join(f"{n} {v:.1f}" for n, v in hz.items())
    evidence += f"; at >= 5 Hz: {fast}"
    if not full_size or not set(REALTIME_NETS) <= set(hz):
        return {
            "claim": claim,
            "reproduced": None,
            "margin": None,
            "evidence": evidence + " (reduced inputs or nets missing: not testable)",
        }
    margin = min(hz[n] for n in REALTIME_NETS) / PAPER["000_fig5_realtime_hz"] - 1
    return {"claim": claim, "reproduced": margin >= 0, "margin": margin, "evidence": evidence}


def shared_backbone_claim(ratios: dict[str, float], testable: bool) -> dict:
    """Paper 000 Fig. 5 note: the triple-task net costs about the same as one single-task
    net. ``ratios[backbone]`` = triple latency / mean single latency; reproduced when every
    ratio is within :data:`ABOUT_SAME` of 1. Margin: the tolerance left by the worst one."""
    claim = "The triple-task network costs about the same as a single-task one (paper 000 Fig. 5)"
    evidence = "triple / mean single latency: " + ", ".join(
        f"{n} {r:.2f}" for n, r in ratios.items()
    )
    if not testable or not ratios:
        return {
            "claim": claim,
            "reproduced": None,
            "margin": None,
            "evidence": evidence + " (profile tiny: not testable)",
        }
    margin = ABOUT_SAME - max(abs(r - 1) for r in ratios.values())
    return {
        "claim": claim,
        "reproduced": margin >= 0,
        "margin": margin,
        "evidence": evidence + f" (within {ABOUT_SAME:.0%} counts as 'about the same')",
    }


def warehouse_claim(params_reduction_pct: float, latency_reduction_pct: float) -> dict:
    """Paper 001 4.3: sharing the backbone cuts both parameters and inference time.
    Margin: the smaller of the two reductions (percentage points)."""
    margin = min(params_reduction_pct, latency_reduction_pct)
    return {
        "claim": "Sharing the backbone cuts parameters and inference time (paper 001 4.3)",
        "reproduced": margin > 0,
        "margin": margin,
        "evidence": f"{params_reduction_pct:.1f} % fewer parameters, "
        f"{latency_reduction_pct:.1f} % less time",
    }


def fps_falls_claim(fps_lo: float, fps_hi: float, lo: int, hi: int) -> dict:
    """Paper 002 5.1, 5.5: FPS falls as pedestrians are added (one by one). Margin: the
    relative fall, 1 - FPS(hi) / FPS(lo)."""
    margin = 1 - fps_hi / fps_lo
    return {
        "claim": "FPS falls as pedestrians are added (paper 002 5.1, 5.5)",
        "reproduced": margin > 0,
        "margin": margin,
        "evidence": f"one by one {fps_lo:.1f} FPS with {lo} -> {fps_hi:.1f} FPS with {hi}",
    }


STREAM_RATIO = 0.9  # target FPS(9 pedestrians) / FPS(1); the thesis reached 0.78
STREAM_ACCURACY_POINTS = 1.0  # streaming may cost at most 1 accuracy point


def streaming_claim(fps: dict, check: dict, lo: str, hi: str, testable: bool) -> dict:
    """Streaming ST-GCN: FPS(hi) / FPS(lo) >= 0.9 (beating the thesis's 45 -> 35, 0.78)
    with the action accuracy within 1 point of per-frame classification. ``fps`` is the
    pedestrians_fps entry (with ``streaming``), ``check`` :func:`~perceptlab.latency.
    chapter.stream_check`'s result. Margin: the smaller of the ratio's and the accuracy's
    room (ratio - 0.9; 1 - |change in points|, in points)."""
    claim = (f"Streaming ST-GCN keeps FPS({hi}) / FPS({lo}) >= {STREAM_RATIO} with accuracy "
             f"within {STREAM_ACCURACY_POINTS:g} point (thesis: 0.78)")  # fmt: skip
    ratio = fps[hi]["streaming"] / fps[lo]["streaming"]
    batched = fps[hi]["batched"] / fps[lo]["batched"]
    evidence = f"FPS ratio streaming {ratio:.2f}, batched every frame {batched:.2f}"
    if "missing" in check or not testable:
        why = check.get("missing", "profile tiny: reduced ST-GCN and data")
        return {"claim": claim, "reproduced": None, "margin": ratio - STREAM_RATIO,
                "evidence": f"{evidence}; accuracy not checked ({why})"}  # fmt: skip
    change = check["change_points"]
    margin = min(ratio - STREAM_RATIO, STREAM_ACCURACY_POINTS - abs(change))
    evidence += (f"; accuracy {100 * check['accuracy_every_frame']:.1f} % per frame, "
                 f"{100 * check['accuracy_streaming']:.1f} % streaming ({change:+.1f} points, "
                 f"{check['decisions']} decisions, {100 * check['stgcn_share']:.0f} % of the "
                 "ST-GCN samples)")  # fmt: skip
    return {"claim": claim, "reproduced": margin >= 0, "margin": margin, "evidence": evidence}


def proposals_claim(ms: float) -> dict:
    """Paper 000 III: the region proposals take 4 ms per frame on one core. A C++ figure
    on other hardware: only the order of magnitude compares, so never decided here."""
    return {
        "claim": "The region proposals run in real time on one core (4 ms, paper 000 III)",
        "reproduced": None,
        "margin": ms / PAPER["000_proposals_ms"] - 1,
        "evidence": f"{ms:.1f} ms per frame here; the paper's 4 ms is a C++ implementation on "
        "other hardware, so only the order of magnitude compares",
    }


def parity_claim(opt_donet: dict, tolerance: dict) -> dict:
    """The fast path keeps the trained DONet's task metrics (1 % relative, orientation
    within 1 degree). ``opt_donet`` is the ``optimisations["person/donet"]`` entry;
    ``tolerance`` is ``{"rel_tol", "abs_tol"}``. Margin: the least tolerance left."""
    from perceptlab.accel import metric_parity

    claim = "The fast path and ONNX Runtime keep the trained DONet's task metrics"
    ref = opt_donet.get("eager_fp32", {}).get("metrics") or {}
    parts, margins, verdicts = [], [], []
    for name in ("fast_path", "onnxruntime"):
        res = opt_donet.get(name, {})
        if not ref or "metrics" not in res:
            parts.append(f"{name}: {res.get('failed') or res.get('skipped') or 'not scored'}")
            continue
        check = metric_parity(ref, res["metrics"], **tolerance)
        verdicts.append(check["ok"])
        margins += [c["tolerance"] - abs(c["change"]) for c in check["checks"].values()]
        parts.append(
            name
            + ": "
            + ", ".join(
                f"{k} {c['change']:+.4f} (tol {c['tolerance']:.3g})"
                for k, c in check["checks"].items()
            )
        )
    if not verdicts:
        return {"claim": claim, "reproduced": None, "margin": None, "evidence": "; ".join(parts)}
    return {
        "claim": claim,
        "reproduced": all(verdicts),
        "margin": min(margins),
        "evidence": "; ".join(parts),
    }


def _ours(res: dict) -> object:
    if "speedup" in res:
        return round(res["speedup"], 3)
    return "failed" if "failed" in res else "skipped"


def results_table(m: dict, *, batch: int, all_threads: int, ratio_threads: int) -> list[dict]:
    """The notebook's final table from its measurements ``m`` (keys as in metrics.json:
    peak_gflops, person_nets, multi_vs_single, pedestrians_fps, stage_shares,
    optimisations, proposal_ms, missing, load)."""
    cpu_note = f"this machine's CPU, batch {batch}; paper: i7-7700H"
    peak, load = m["peak_gflops"], m["load"]
    table = [
        {
            "quantity": "fp32 matmul ceiling, GFLOP/s (1 thread / all)",
            "paper": None,
            "ours": f"{peak['1']:.0f} / {peak[str(all_threads)]:.0f}",
            "note": f"measured in this run; 1-min load average {load[0]:.1f} at the start, "
            f"{load[1]:.1f} at the end, on {all_threads} usable cores (above the core "
            "count, other work shared the CPU and slowed every timing)",
        }
    ]
    from perceptlab.person.models import BACKBONES

    names = {b.name: b.paper_name for b in BACKBONES}
    for n, e in (m.get("person_nets") or {}).items():
        table.append(
            {
                "quantity": f"{names.get(n, n)}: batch of {batch}, Hz on CPU",
                "paper": ">= 5" if n in REALTIME_NETS else "< 5",
                "ours": f"{e['hz_1thread']:.2f} (1 thread) / {e['hz']:.2f} ({all_threads})",
                "note": f"{cpu_note}; {100 * e['share_of_peak_1thread']:.1f} % / "
                f"{100 * e['share_of_peak']:.1f} % of matmul peak",
            }
        )
    for n, v in (m["multi_vs_single"].get("per_backbone") or {}).items():
        table.append(
            {
                "quantity": f"{n}: triple-task / one single-task latency",
                "paper": "hardly differ",
                "ours": round(v["multi_vs_one_single"], 3),
                "note": f"parameters triple / 3 singles: {v['params_ratio']:.3f}",
            }
        )
    wh = m["multi_vs_single"].get("paper001") or {}
    if "params_reduction_pct" in wh:
        table += [
            {
                "quantity": "Table 4: parameter reduction, multi-task vs single-task (%)",
                "paper": 39,
                "ours": round(wh["params_reduction_pct"], 1),
                "note": "MobileNetV3-Small heads here vs YOLOv8-L; paper's sum includes its "
                "1.47 M localiser",
            },
            {
                "quantity": "Table 4: time reduction, multi-task vs single-task (%)",
                "paper": 35,
                "ours": round(wh["latency_reduction_pct"], 1),
                "note": f"paper: RTX 3090 (37.8 % on Xavier); ours: CPU, {ratio_threads} thread(s)",
            },
        ]
    fps = m.get("pedestrians_fps") or {}
    if fps and "missing" not in fps:
        lo, hi = min(fps, key=int), max(fps, key=int)
        for mode in ("one_by_one", "batched", "streaming"):
            if mode not in fps[lo]:
                continue
            how = (
                " (ST-GCN on a fixed budget of pedestrians per frame)"
                if mode == "streaming"
                else ""
            )
            table.append(
                {
                    "quantity": f"end-to-end FPS, {lo} -> {hi} pedestrians "
                    f"({mode.replace('_', ' ')})",
                    "paper": "45 -> 35 (ratio 0.78)",
                    "ours": f"{fps[lo][mode]:.1f} -> {fps[hi][mode]:.1f} "
                    f"(ratio {fps[hi][mode] / fps[lo][mode]:.2f})",
                    "note": "paper: GPU with OpenPose; ours: CPU, keypoints from the "
                    "twin (no pose net)" + how,
                }
            )
    st = (m.get("stage_shares") or {}).get("stages", {}).get("ST-GCN (action)")
    if st:
        table.append(
            {
                "quantity": "ST-GCN share of the pipeline's run time (cProfile)",
                "paper": "15.15 % GPU / 43.38 % CPU",
                "ours": f"{100 * st['share']:.1f} %",
                "note": "paper's share includes OpenPose in the total (Fig. 7.2)",
            }
        )
    for model, per in m["optimisations"].items():
        for v, res in per.items():
            if v == "eager_fp32":
                continue
            change = res.get("metric_change")
            note = (
                res.get("failed")
                or res.get("skipped")
                or res.get("not_scored")
                or "metric change: "
                + (
                    ", ".join(f"{k} {d:+.4f}" for k, d in change.items())
                    or "not scored (random weights)"
                )
            )
            table.append(
                {
                    "quantity": f"{model}: {v} speed-up over eager fp32",
                    "paper": "+73 % FPS (fp16 + no refinement stages)"
                    if v == "fp16_cuda"
                    else None,
                    "ours": _ours(res),
                    "note": note,
                }
            )
    for name, target in FAST_TARGETS_HZ.items():
        res = m["optimisations"].get(f"person/{name}", {}).get("fast_path", {})
        if "median_ms" in res:
            table.append(
                {
                    "quantity": f"{name}: fast path, Hz at batch {batch}",
                    "paper": f"target >= {target:g} (2 threads)",
                    "ours": round(1e3 / res["median_ms"], 2),
                    "note": f"{res['threads']} thread(s), on a machine with load "
                    f"{load[0]:.1f}; speed-up over eager {res['speedup']:.2f}",
                }
            )
    if m.get("proposal_ms") is not None:
        proposal = m.get("proposal") or {}
        faults, base = proposal.get("minor_faults_per_call"), proposal.get("baseline")
        backend = {"numba": "compiled loops (Numba)", "numpy": "numpy"}.get(
            proposal.get("backend"), "numpy"
        )
        table.append(
            {
                "quantity": "region proposals per Kinect2 frame, one core (ms)",
                "paper": 4,
                "ours": round(m["proposal_ms"], 2),
                "note": f"paper: i7-7700H, C++ [7]; ours: RegionProposer, {backend} and OpenCV"
                + ("" if faults is None else f", {faults:.0f} page faults per call")
                + (
                    ""
                    if not base
                    else f"; its numpy path {base['median_ms']:.2f} ms "
                    f"({m['proposal_ms'] / base['median_ms']:.2f}x of it)"
                ),
            }
        )
    for part, why in m["missing"].items():
        table.append(
            {"quantity": f"{part}: not measured", "paper": None, "ours": None, "note": why}
        )
    return table
