"""``make bench`` for paper 002: end-to-end frames/s for 1, 5 and 9 pedestrians.

The thesis's experiment (sections 5.1, 5.5, Figure 5.8) on our pipeline, from keypoints
on (no pose estimator here): ST-GCN per pedestrian, one forward pass each, all in one
batch, or streaming (:class:`.pipeline.StreamingActions`: ST-GCN on one pedestrian per
frame, the others' decisions held), with head pose and distances, 20-frame tracks,
random weights (speed does not depend on them), on the CPU with one thread (on a shared
machine two OpenMP threads ran ten times slower than one; set ``threads`` for an idle
one). Also the pose tracker's frames/s for the same crowds (one global assignment per
frame).
"""

from __future__ import annotations

from perceptlab.pedestrians.pipeline import (
    StreamingActions,
    build_frame,
    build_models,
    run_pipeline,
)
from perceptlab.pedestrians.tracking import track_frames
from perceptlab.profiling.timing import interleaved_latency, measure_latency


def run(quick: bool = False, threads: int = 1) -> dict:
    """Frames/s and median ms per frame of the pipeline and the tracker for 1, 5, 9 people.

    Pipeline keys ``{size}_{n}_pedestrians_{mode}_{fps|median_ms}`` for the full and the
    tiny ST-GCN (size) and the modes one_by_one, batched and streaming, and
    ``{size}_streaming_fps_ratio_9_to_1`` (the thesis: 35 / 45 = 0.78, batched); tracker
    keys ``tracker_{n}_pedestrians_fps`` over 20-frame tracks. The pipeline: 20 timed
    rounds over the counts after one warm-up each (3 with ``quick``); the tracker: 10.
    """
    out: dict = {"threads": threads, "track_frames": 20}
    counts = (1, 5, 9)
    crowds = {n: build_frame(n, seed=n)[:2] for n in counts}  # (tracks, ids)
    for size in ("full", "tiny"):
        models = build_models(tiny=size == "tiny", seed=0)
        streams = {n: StreamingActions(models, budget=1) for n in counts}  # warm-up: all new
        for mode in ("one_by_one", "batched", "streaming"):
            # the counts in interleaved rounds: their ratio does not pick up load drift
            calls = {n: _pipeline_call(crowds[n], models, mode, streams[n]) for n in counts}
            lat = interleaved_latency(
                calls,
                warmup=1,
                repeats=3 if quick else 20,
                threads=threads,
            )
            for n, v in lat.items():
                out[f"{size}_{n}_pedestrians_{mode}_fps"] = round(1e3 / v["median_ms"], 2)
                out[f"{size}_{n}_pedestrians_{mode}_median_ms"] = round(v["median_ms"], 2)
        out[f"{size}_streaming_fps_ratio_9_to_1"] = round(
            out[f"{size}_1_pedestrians_streaming_median_ms"]
            / out[f"{size}_9_pedestrians_streaming_median_ms"],
            3,
        )
    for n in counts:
        frames = list(crowds[n][0].transpose(1, 0, 2, 3))  # (T, P, 18, 3): one per frame
        lat = measure_latency(
            lambda f=frames: track_frames(f), warmup=1, repeats=3 if quick else 10, threads=threads
        )
        out[f"tracker_{n}_pedestrians_fps"] = round(len(frames) * 1e3 / lat["median_ms"], 1)
    return out


def _pipeline_call(crowd, models, mode: str, stream: StreamingActions):
    """One frame of the pipeline for ``crowd`` = (tracks, ids) in ``mode`` (one_by_one,
    batched or streaming through ``stream``), as a callable of no arguments."""
    tracks, ids = crowd
    kw = {"stream": stream} if mode == "streaming" else {"batched": mode == "batched"}
    return lambda: run_pipeline(tracks, models, ids=ids, **kw)
