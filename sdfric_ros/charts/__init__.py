"""Charts and reports (matplotlib's object-oriented API on the Agg canvas; never pyplot, never rclpy).

``figure``      new figures, saving PNG/SVG, colours
``curves``      boundary curves + CSV, the simulated grid and its agreement with a limit (no matplotlib)
``stability``   Fig. 1, 3, 4 and the brute-force simulated chart
``basin``       the basin of attraction in (x0, v0) at one (tau, kp) point and its rest boundary
``robust``      P(rest) of a sweep (arrays read from its Zarr store) with the nominal limits
``histories``   Fig. 5/6 time histories and a recorded bag's history (from arrays)
``report``      ``sdfric report``: Markdown + self-contained HTML
"""

__all__ = ["KINDS"]

#: ``sdfric chart --kind``: the paper's Fig. 1, Fig. 3, Fig. 4, the brute-force simulated chart, the delay
#: chart, the basin of attraction and the robust-stability chart of a sweep.
KINDS = ("dimensionless-frictionless", "dimensionless-friction", "dimensional", "simulated", "delay", "basin",
         "robust")
