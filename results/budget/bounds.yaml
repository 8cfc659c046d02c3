# The normalisation of this study: the bounds that results/reproduction/report normalised by
# (its min-max per task over its 258 runs at 180k frames, and every evaluation of them;
# metrics.json, settings.normalisation.bounds). On this one scale the budget study's scores
# compare with the reproduction's, and a score above 1 is a return above any the reproduction saw.
balance: {low: -16.152594757080077, high: 57.81055183410645}
discovery: {low: 0.0, high: 3.9}
wheel: {low: -5.000000476837158, high: -3.004152202606201}
