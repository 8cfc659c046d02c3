"""Statistics of results, with no simulator, plotting or CLI: rliable's aggregate metrics and
interval estimates (:mod:`.metrics`), percentile bootstraps of the headline gain and of
correlations (:mod:`.bootstrap`), and score normalisation (:mod:`.normalise`)."""
