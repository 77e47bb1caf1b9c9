"""The commands of ``hsn-sim`` that have modules of their own (:mod:`hsn_sim.cli` assembles them): each
parses its arguments into a library call. ``add_parsers`` adds a module's commands to the parser."""
