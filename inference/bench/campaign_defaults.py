"""The campaign's defaults and limits (:mod:`hgm.inference.bench.campaign`), apart so that
``hgm --help`` reads them without importing the planner (numpy only, no scipy or numba)."""

#: Most missions of one campaign.
MAX_MISSIONS = 10_000

#: The information weight a campaign plans with unless told: the planner's own default.
#: Measured (docs/results/bench_campaign.md: 30 missions from the prior, breezy site, N = 25,
#: Q = 4, the oracle the campaign's own search on the true leg times): lambda = 0 and +1
#: flew the same plans in every mission; -1 changed plans from mission 1 on but not the
#: outcome (paired flown ratio -1 / 0: 1.000 [0.995, 1.005]); the refits did pay a little
#: (flown refitted / prior-only, missions 1-29: 0.988 [0.974, 0.995] for lambda 0, 0.986
#: [0.975, 0.995] for +1, 0.988 [0.974, 1.011] for -1). Epistemic value did not pay there
#: (weighed by beta = 0.002 it is about a hundredth of the risk gaps between the candidate
#: plans), so the default stays +1.
DEFAULT_LAMBDA = 1.0
