"""The pure core: physics, stability, envelope estimation, configuration, errors (numpy, scipy, PyYAML only).

Nothing here imports rclpy, matplotlib or any other subpackage of sdfric_ros
(the import rules are tested: ``test/test_import_rules.py``).  Modules:

``errors``          the one error family (InputError: exit 2; RuntimeFailure: exit 1)
``contracts``       Outcome and Envelope enums, TypedDicts of the JSON objects
``parameters``      SI parameters with validation, dimensionless groups
``exponential``     cancellation-free exponential functions of the closed form
``simulator``       the exact event-driven simulator (scalar)
``batch``           the same, vectorised over parameter grids
``reference``       scipy ``solve_ivp`` with events (tests and benchmarks only)
``stability``       Eq. 3, 14-17, frictionless limits, Eq. 23-24, describing function
``envelope``        half-cycle amplitudes and the fitted envelope map
``point_analysis``  one point every way (the CLI's JSON) and the one predicted envelope
``config``          YAML configurations (paper.yaml and ROS params files)
``diagnostics``     the monitor <-> analyze key contract and value text format
``formatting``      values as text for people
``files``           output paths checked before any computing
``progress``        the progress bar (terminals only)
"""

from sdfric_ros.core.contracts import Envelope, Outcome, TABLE1_VELOCITY_AMPLITUDE
from sdfric_ros.core.errors import (BagError, BagWriteError, ConfigError, InputError, ParameterError, RuntimeFailure,
                                    SdfricError, UsageError)
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState, dimensionless
from sdfric_ros.core.simulator import SimulationResult, simulate

__all__ = ["Envelope", "Outcome", "TABLE1_VELOCITY_AMPLITUDE", "BagError", "BagWriteError", "ConfigError",
           "InputError", "ParameterError", "RuntimeFailure", "SdfricError", "UsageError", "ControlParameters",
           "DiskParameters", "InitialState", "dimensionless", "SimulationResult", "simulate"]
