"""The published experimental values of Ertugrul & Kaynak (2000), Sec. 5.

The SCARA experiment's initial sliding-surface slopes, gains, their limits, the NN2
rates, NN1's learning rate and the sample time, as restated in docs/equations.md
("Published values"). NSMC's faithful form uses all of them; the
classical SMC baselines start from the same G and K, as the paper compares them.
"""

PAPER_G_INIT = ((20.0, 0.0, 1.0, 0.0), (0.0, 20.0, 0.0, 1.0))
PAPER_G_MAX = ((100.0, 0.0, 5.0, 0.0), (0.0, 100.0, 0.0, 5.0))
PAPER_G_MIN = ((1.0, 0.0, 0.5, 0.0), (0.0, 1.0, 0.0, 0.5))
PAPER_K_INIT = ((400.0, 0.0), (0.0, 135.0))
PAPER_K_MAX = ((500.0, 1.0), (1.0, 200.0))
PAPER_K_MIN = ((20.0, -1.0), (-1.0, 1.0))
PAPER_GAMMAS = (10.0, 1.0, 0.5, 1e-4)
PAPER_MU = 0.04
PAPER_TS = 0.002
