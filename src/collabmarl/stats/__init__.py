"""Statistics of results, with no simulator, plotting or CLI: rliable's aggregate metrics and
interval estimates (:mod:`.metrics`) and score normalisation (:mod:`.normalise`)."""
