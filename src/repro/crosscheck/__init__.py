"""Independent cross-checks of the synthesis: the product game (:mod:`~repro.crosscheck.product`),
Storm on its MDP special case (:mod:`~repro.crosscheck.storm_check`) and an explicit game solver
(:mod:`~repro.crosscheck.game_check`)."""
