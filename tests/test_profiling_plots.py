import matplotlib

from perceptlab.profiling import plots as pp


def _texts(fig):
    return [t.get_text() for ax in fig.axes for t in ax.texts]


def test_runtime_vs_ranking_draws_one_series_per_setting_and_the_realtime_line():
    fig = pp.plot_runtime_vs_ranking(
        {"CPU, 1 thread": {"a": 50.0, "b": 400.0}, "CPU, 2 threads": {"a": 30.0, "b": 250.0}},
        {"a": 2.0, "b": 2.0},
        {"a": 10, "b": 1000},
        labels={"a": "A (2-2-2)"},
        batch=20,
    )
    ax = fig.axes[0]
    assert len(ax.collections) == 2  # one scatter per setting
    sizes = ax.collections[0].get_sizes()
    assert sizes[1] > sizes[0]  # area grows with the parameter count
    assert ax.lines[0].get_xdata()[0] == 200.0  # 5 Hz = 200 ms per batch
    assert "A (2-2-2)" in [t.get_text() for t in ax.texts] and " 5 Hz" in _texts(fig)
    assert ax.yaxis_inverted() and ax.get_xscale() == "log"
    matplotlib.pyplot.close(fig)


def test_stage_shares_and_speedups_and_fps():
    fig = pp.plot_stage_shares(
        {
            "total_s": 0.01,
            "other_share": 0.25,
            "stages": {"a": {"share": 0.5}, "b": {"share": 0.25}},
        }
    )
    assert [round(p.get_width()) for p in fig.axes[0].patches] == [50, 25, 25]
    assert "50.0 %" in _texts(fig)
    fig = pp.plot_speedups(
        {"m": {"eager_fp32": {"speedup": 1.0}, "v1": {"speedup": 2.0}, "v2": {"failed": "no GPU"}}}
    )
    heights = [p.get_height() for p in fig.axes[0].patches]
    assert heights[0] == 2.0 and "x" in _texts(fig)  # the failed one is marked
    fig = pp.plot_fps_vs_people({"ours": {"1": 30.0, "9": 10.0}}, {"paper": {"1": 45, "9": 35}})
    assert [list(line.get_ydata()) for line in fig.axes[0].lines] == [[30.0, 10.0], [45, 35]]
    matplotlib.pyplot.close("all")
