"""The all-controllers error figure: one panel per controller on shared axes, the final
window's RMS per joint in its title, the final window drawn after the first."""

from __future__ import annotations

import numpy as np

from nsmc.controllers import PD, ComputedTorque
from nsmc.plants import TwoLinkArm
from nsmc.plots import fig_compare_errors
from nsmc.sim import simulate
from nsmc.trajectories import paper_reference


def test_one_panel_per_controller_with_its_final_rms():
    arm, ref = TwoLinkArm.paper(), paper_reference()
    runs = {name: simulate(arm, c, ref, 1.0, initial_error=[0.1, 0.1])
            for name, c in (("pd", PD()), ("soft_pd", PD(Kp=[50.0, 20.0], Kd=[5.0, 2.0])),
                            ("computed_torque", ComputedTorque(nominal=arm)))}
    fig = fig_compare_errors(runs, (0.0, 0.4), (0.6, 1.0), ncols=2)
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert len(shown) == 3 and len(fig.axes) == 4  # a 2 x 2 grid, the spare one hidden
    for ax, (name, r) in zip(shown, runs.items(), strict=True):
        k = (r.t >= 0.6 - 1e-12) & (r.t < 1.0 - 1e-12)
        rms = np.sqrt(np.mean(r.e[k] ** 2, axis=0))
        title = ax.get_title()
        assert title.startswith(name + "\n")
        assert " / ".join(f"{v:.2g}" for v in rms) in title
        # both joints in both windows; the final window starts after the first and a gap
        lines = ax.get_lines()
        assert len(lines) == 4
        starts = sorted(float(ln.get_xdata()[0]) for ln in lines)
        assert starts[0] == 0.0 and starts[-1] > 0.4
        assert ax.get_yscale() == "symlog"
    assert shown[0].get_ylim() == shown[-1].get_ylim()
    # saving tidies every axis but keeps the broken time axis's own ticks
    from nsmc.plots import _tidy_all

    _tidy_all(fig)
    labels = [t.get_text() for t in shown[-1].get_xticklabels()]
    assert labels == ["0", "0.2", "0.4", "0.6", "0.8", "1"]
