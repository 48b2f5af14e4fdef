"""make bench rows of paper 002: every mode of the pipeline timed, the streaming ratio
computed from the same run's medians (no speed is asserted)."""

from perceptlab.pedestrians import bench


def test_bench_times_every_mode_and_derives_the_streaming_ratio():
    r = bench.run(quick=True)
    for size in ("full", "tiny"):
        for n in (1, 5, 9):
            for mode in ("one_by_one", "batched", "streaming"):
                key = f"{size}_{n}_pedestrians_{mode}"
                assert r[f"{key}_median_ms"] > 0
                assert abs(r[f"{key}_fps"] - 1e3 / r[f"{key}_median_ms"]) < 0.02 * r[f"{key}_fps"]
        ratio = (
            r[f"{size}_1_pedestrians_streaming_median_ms"]
            / (r[f"{size}_9_pedestrians_streaming_median_ms"])
        )
        assert abs(r[f"{size}_streaming_fps_ratio_9_to_1"] - ratio) < 2e-3
    assert r["tracker_9_pedestrians_fps"] > 0
